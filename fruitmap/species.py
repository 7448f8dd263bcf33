"""The fruit species fruitmap knows, with the per-species constants the method uses.

Numbers from the design brief (Sec. 3), which takes them from the paper's reference code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from fruitmap.errors import NotFoundError


@dataclass(frozen=True)
class SpeciesInfo:
    """Constants of one species; lengths in metres."""

    name: str
    # Radius of a sphere around the object-frame origin that holds every fruit of the species.
    radius_bound_m: float
    # DeepSDF truncation of the signed distance.
    clamp_distance_m: float
    # Marching-cubes grid step for the completed mesh.
    mesh_resolution_m: float
    # Plausible fruit height (along object +z), for generators and sanity checks.
    height_range_m: tuple[float, float]
    # The completer's per-species defaults: every CompletionParams field named here that a
    # request leaves unset (None) takes this value. Why each differs (docs/completer.md):
    # - surface_huber_m: the reference's 1 cm for every species let stray leaf points pull
    #   strawberries ("Surface Huber threshold");
    # - view_consistency: dropping points the views contradict helped strawberries and cost
    #   peppers 10 % time for no accuracy ("View consistency");
    # - latent_weight: depends on the shipped prior's code scale ("Latent weight");
    # - relative_decrease_tolerance, hypothesis_iterations: a looser LM stop and shorter
    #   hypothesis fits bring the pepper under its time target at equal accuracy; on
    #   strawberries they were mixed ("CPU sampling defaults");
    # - restart_below_coverage: refitting mostly unseen strawberries from five rotations fixed
    #   their axis ambiguity; peppers did not need it ("Restarts of mostly unseen fruits").
    completer_defaults: Mapping[str, float | int | bool]


SPECIES: dict[str, SpeciesInfo] = {
    "sweet_pepper": SpeciesInfo(
        "sweet_pepper",
        0.08,
        0.1,
        0.002,
        (0.060, 0.120),
        MappingProxyType(
            {
                "surface_huber_m": 0.005,
                "view_consistency": False,
                "latent_weight": 3e-5,
                "relative_decrease_tolerance": 1e-2,
                "hypothesis_iterations": 2,
                "restart_below_coverage": 0.0,
            }
        ),
    ),
    "strawberry": SpeciesInfo(
        "strawberry",
        0.04,
        0.05,
        0.001,
        (0.020, 0.050),
        MappingProxyType(
            {
                "surface_huber_m": 0.003,
                "view_consistency": True,
                "latent_weight": 2e-4,
                "relative_decrease_tolerance": 3e-3,
                "hypothesis_iterations": 3,
                "restart_below_coverage": 0.4,
            }
        ),
    ),
}

# Disjoint seed ranges, so that no shape used to train a prior is ever used to evaluate it.
TRAINING_SEEDS = range(0, 1_000_000)
HELD_OUT_SEEDS = range(1_000_000, 2_000_000)
SCENE_SEEDS = range(2_000_000, 3_000_000)


def species_info(name: str) -> SpeciesInfo:
    """The constants of species `name`; NotFoundError names the known species."""
    try:
        return SPECIES[name]
    except KeyError:
        known = ", ".join(sorted(SPECIES))
        raise NotFoundError(
            f"unknown species {name!r}; known species: {known}", reason="UNKNOWN_SPECIES"
        ) from None
