"""Per-species completer defaults: unset parameters take the species' value, set ones win."""

from __future__ import annotations

import pytest

from fruitmap.completer.pipeline import resolved_params
from fruitmap.completer.types import CompletionParams
from fruitmap.species import SPECIES, species_info


@pytest.mark.parametrize("species", sorted(SPECIES))
def test_unset_fields_take_the_species_value_and_set_fields_win(species: str) -> None:
    info = species_info(species)
    resolved = resolved_params(species, CompletionParams())
    for name, value in info.completer_defaults.overrides().items():
        assert getattr(resolved, name) == value
    explicit = resolved_params(species, CompletionParams(latent_weight=0.0005))
    assert explicit.latent_weight == 0.0005
    assert explicit.surface_huber_m == info.completer_defaults.surface_huber_m


@pytest.mark.parametrize("species", sorted(SPECIES))
def test_fields_no_one_sets_keep_the_defaults(species: str) -> None:
    resolved = resolved_params(species, CompletionParams(ray_samples=30))
    assert resolved.ray_samples == 30
    assert resolved.max_iterations == CompletionParams().max_iterations


def test_a_species_sets_its_mesh_step() -> None:
    assert species_info("sweet_pepper").mesh_resolution_m == 0.002
    assert species_info("strawberry").mesh_resolution_m == 0.001
    assert resolved_params("strawberry", CompletionParams()).mesh_resolution_m == 0.001
