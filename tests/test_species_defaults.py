"""Per-species completer defaults: unset parameters take the species' value, set ones win."""

from __future__ import annotations

import dataclasses

import pytest

from fruitmap.completer.pipeline import resolved_params
from fruitmap.completer.types import CompletionParams
from fruitmap.species import SPECIES, species_info


def test_every_species_default_names_a_parameter_that_defaults_to_unset() -> None:
    fields = {f.name: f.default for f in dataclasses.fields(CompletionParams)}
    for info in SPECIES.values():
        for name in info.completer_defaults:
            assert name in fields, f"{info.name}: {name} is not a CompletionParams field"
            assert fields[name] is None, f"{name} must default to None to be a species default"


@pytest.mark.parametrize("species", sorted(SPECIES))
def test_unset_fields_take_the_species_value_and_set_fields_win(species: str) -> None:
    info = species_info(species)
    resolved = resolved_params(species, CompletionParams())
    for name, value in info.completer_defaults.items():
        assert getattr(resolved, name) == value
    explicit = resolved_params(species, CompletionParams(latent_weight=0.0005))
    assert explicit.latent_weight == 0.0005
    assert explicit.surface_huber_m == info.completer_defaults["surface_huber_m"]


@pytest.mark.parametrize("species", sorted(SPECIES))
def test_every_species_sets_every_field_that_defaults_to_unset(species: str) -> None:
    resolved = resolved_params(species, CompletionParams())
    unset = [f.name for f in dataclasses.fields(resolved) if getattr(resolved, f.name) is None]
    # The mesh step comes from SpeciesInfo.mesh_resolution_m (the prior files' species constant).
    assert unset == ["mesh_resolution_m"], f"{species} has no default for {unset}"
