"""A first species definition from a few scans of a species fruitmap does not ship.

The radius bound holds the largest scan with a margin; every other length (clamp distance,
mesh step, the completer's length parameters) is the nearest shipped species' (by radius bound)
scaled by the ratio of the radius bounds, so the new species is treated as that one would be at
its size. The size ranges are the scans' own, widened. It is a starting point to check and edit,
not a measured definition: `fruitmap prior train` writes it beside the prior and says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.species import SPECIES
from fruitmap.species_definition import SpeciesDefinition, parse_definition

# Room between the largest scan and the radius bound (SDF samples reach a little beyond the
# surface, and the species' fruits vary beyond the few scans seen); the shipped species have
# 1.3-1.6 x half their largest height.
RADIUS_MARGIN = 1.3
# The scans' heights and diameters widened by this on each side give the plausible ranges.
SIZE_MARGIN = 0.15
# The range the completer accepts for its marching-cubes step (CompletionParams).
MESH_STEP_RANGE_M = (0.0005, 0.02)


def derive_definition(name: str, meshes: Sequence[trimesh.Trimesh]) -> SpeciesDefinition:
    """A definition of species `name` from `meshes` (object frame: metres, +z to the peduncle,
    centred, as fruitmap.shapes.scan_import gives them)."""
    if not meshes:
        raise InvalidArgumentError(
            "a species definition needs at least one mesh", reason="NO_USABLE_MESH"
        )
    reach_m = max(float(np.linalg.norm(mesh.vertices, axis=1).max()) for mesh in meshes)
    radius_m = math.ceil(RADIUS_MARGIN * reach_m * 1000.0) / 1000.0  # whole millimetres
    nearest = min(SPECIES.values(), key=lambda s: abs(math.log(radius_m / s.radius_bound_m)))
    ratio = radius_m / nearest.radius_bound_m
    heights = [float(mesh.extents[2]) for mesh in meshes]
    diameters = [float(max(mesh.extents[0], mesh.extents[1])) for mesh in meshes]
    step_m = float(np.clip(round(nearest.mesh_resolution_m * ratio, 4), *MESH_STEP_RANGE_M))
    return parse_definition(
        {
            "name": name,
            "description": (
                f"derived from {len(meshes)} scans by `fruitmap prior train` (lengths scaled "
                f"from {nearest.name} by {ratio:.2f}); check and edit"
            ),
            "radius_bound_m": radius_m,
            "clamp_distance_m": round(nearest.clamp_distance_m * ratio, 4),
            "mesh_resolution_m": min(step_m, radius_m / 2),
            "height_range_m": _widened(heights, radius_m),
            "diameter_range_m": _widened(diameters, radius_m),
            "plausible_scale_factors": list(nearest.plausible_scale_factors),
            "admissible_scale_factors": list(nearest.admissible_scale_factors),
            "max_tilt_deg": nearest.max_tilt_deg,
            "segmenter_classes": [name],
            "completer_defaults": _scaled_defaults(nearest, ratio),
        },
        source=f"the definition derived for {name!r}",
    )


def _widened(values: list[float], radius_m: float) -> list[float]:
    """[min, max] of `values` widened by SIZE_MARGIN, the max kept inside the radius bound."""
    low = round((1.0 - SIZE_MARGIN) * min(values), 4)
    high = round(min((1.0 + SIZE_MARGIN) * max(values), 2.0 * radius_m), 4)
    return [max(low, 1e-4), high]


def _scaled_defaults(nearest: SpeciesDefinition, ratio: float) -> dict:
    """The nearest species' completer settings, its lengths (names ending in _m) scaled."""
    overrides = nearest.completer_defaults.overrides()
    overrides.pop("mesh_resolution_m", None)  # a field of the definition itself
    return {
        name: round(value * ratio, 5) if name.endswith("_m") else value
        for name, value in overrides.items()
    }
