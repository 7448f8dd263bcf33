"""The fruit species fruitmap knows, with the per-species constants the method uses.

Numbers from the design brief (Sec. 3), which takes them from the paper's reference code.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    # Huber threshold of the completer's surface term (the reference's 1 cm for every species
    # let stray leaf points pull strawberries; docs/completer.md, "Surface Huber threshold").
    surface_huber_m: float
    # Whether the completer drops submap points that its views contradict (view_consistency.py):
    # it helped strawberries (leaf points next to a small fruit) and cost peppers 10 % time for
    # no accuracy (docs/completer.md, "View consistency").
    view_consistency: bool
    # Weight w_r of the completer's latent regulariser w_r ||z||^2 for the shipped prior (the
    # paper: 0.0005). It depends on the prior's code scale; measured per prior on the benchmark
    # cases (docs/completer.md, "Latent weight").
    latent_weight: float


SPECIES: dict[str, SpeciesInfo] = {
    "sweet_pepper": SpeciesInfo(
        "sweet_pepper", 0.08, 0.1, 0.002, (0.060, 0.120), 0.005, False, 3e-5
    ),
    "strawberry": SpeciesInfo("strawberry", 0.04, 0.05, 0.001, (0.020, 0.050), 0.003, True, 2e-4),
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
