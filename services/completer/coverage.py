"""How much of a completed fruit was actually seen: the observed fraction of its surface.

The share of the mesh's vertices within 4 mm of an observed (cleaned) point. Marching-cubes
vertices are spread about evenly over the surface, so this is close to the share of the surface
area that the points cover. 4 mm: the points are 3 mm voxel means with about 1 mm depth noise.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

COVERAGE_DISTANCE_M = 0.004


def observed_fraction(
    vertices_world: np.ndarray, points_world: np.ndarray, distance_m: float = COVERAGE_DISTANCE_M
) -> float:
    """Fraction of `vertices_world` (V, 3) within `distance_m` of a point of `points_world`."""
    if len(vertices_world) == 0 or len(points_world) == 0:
        return 0.0
    distances, _ = cKDTree(np.asarray(points_world)).query(
        np.asarray(vertices_world, dtype=np.float64), k=1, distance_upper_bound=distance_m
    )
    return float(np.mean(np.isfinite(distances)))
