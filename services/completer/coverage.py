"""What the observations say about a completed fruit: how much of it was seen, and how much of
it the views rule out.

- observed fraction: the share of the mesh's vertices within 4 mm of an observed (cleaned)
  point. Marching-cubes vertices are spread about evenly over the surface, so this is close to
  the share of the surface area that the points cover. 4 mm: the points are 3 mm voxel means
  with about 1 mm depth noise.
- contradicted fraction: the share of the mesh's vertices that a view contradicts, by the test
  the point clean-up uses (view_consistency.contradicted_points: the camera measured depth
  behind the vertex, so its rays passed through it; or it saw the vertex but not as fruit).
  Occluded vertices get no vote. A mesh that the prior could not bend to the fruit (a shape
  outside its species, a fruit far smaller than the species) spills into space the views saw
  empty: measured 0.18-0.59 for such fits, at most 0.14 for good ones (docs/completer.md).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fruitmap.completer.types import ViewObservation
from fruitmap.completer.view_consistency import contradicted_points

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


def contradicted_fraction(vertices_world: np.ndarray, views: list[ViewObservation]) -> float:
    """Fraction of `vertices_world` (V, 3) that at least one of `views` contradicts (0 without
    views or vertices: nothing to contradict them)."""
    if len(vertices_world) == 0 or not views:
        return 0.0
    contradicted = contradicted_points(np.asarray(vertices_world, dtype=np.float64), views)
    return float(np.mean(contradicted))
