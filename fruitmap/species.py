"""The fruit species fruitmap knows, with the per-species constants the method uses.

Sizes from the design brief (Sec. 3), which takes them from the paper's reference code. Each
species also says which completion parameters it sets differently from the defaults of
`fruitmap.completer.parameters` (the decision records in docs/decisions/ give the reasons).
"""

from __future__ import annotations

from dataclasses import dataclass

from fruitmap.completer.parameters import CompletionParams
from fruitmap.errors import look_up


@dataclass(frozen=True)
class SpeciesInfo:
    """Constants of one species; lengths in metres."""

    name: str
    # Radius of a sphere around the object-frame origin that holds every fruit of the species.
    radius_bound_m: float
    # DeepSDF truncation of the signed distance.
    clamp_distance_m: float
    # Plausible fruit height (along object +z), for generators and sanity checks.
    height_range_m: tuple[float, float]
    # The completion parameters this species sets (typed partial overrides: a request's own
    # settings win over them, they win over the defaults).
    completer_defaults: CompletionParams

    @property
    def mesh_resolution_m(self) -> float:
        """Marching-cubes grid step of the species' completed meshes."""
        return self.completer_defaults.mesh_resolution_m


# The completion parameters each species sets differently from the defaults (the decision
# records in docs/decisions/ say why; everything else takes fruitmap.completer.parameters').
SWEET_PEPPER_COMPLETION = CompletionParams(
    mesh_resolution_m=0.002, surface_huber_m=0.005,  # decision 013
    latent_weight=3e-5,  # decision 010
    relative_decrease_tolerance=1e-2, hypothesis_iterations=2,  # decision 011
)  # fmt: skip
STRAWBERRY_COMPLETION = CompletionParams(
    mesh_resolution_m=0.001, surface_huber_m=0.003,  # decision 013
    latent_weight=2e-4,  # decision 010
    view_consistency=True,  # decision 014
    restart_below_coverage=0.4,  # decision 012
)  # fmt: skip

SPECIES: dict[str, SpeciesInfo] = {
    "sweet_pepper": SpeciesInfo(
        name="sweet_pepper", radius_bound_m=0.08, clamp_distance_m=0.1,
        height_range_m=(0.060, 0.120), completer_defaults=SWEET_PEPPER_COMPLETION,
    ),
    "strawberry": SpeciesInfo(
        name="strawberry", radius_bound_m=0.04, clamp_distance_m=0.05,
        height_range_m=(0.020, 0.050), completer_defaults=STRAWBERRY_COMPLETION,
    ),
}  # fmt: skip

# Disjoint seed ranges, so that no shape used to train a prior is ever used to evaluate it.
TRAINING_SEEDS = range(0, 1_000_000)
HELD_OUT_SEEDS = range(1_000_000, 2_000_000)
SCENE_SEEDS = range(2_000_000, 3_000_000)


def species_info(name: str) -> SpeciesInfo:
    """The constants of species `name`; NotFoundError names the known species."""
    return look_up(
        SPECIES, name, f"unknown species {name!r}; known species", reason="UNKNOWN_SPECIES"
    )
