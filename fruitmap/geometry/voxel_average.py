"""Average points per voxel: the density a TSDF of that voxel size keeps of a surface."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from fruitmap.geometry.camera import back_project
from fruitmap.map_resolution import FRUIT_VOXEL_M

# Beyond this many voxel cells in the points' key box a single int64 key could overflow.
_MAX_LINEAR_KEYS = 2**62


def voxel_downsample(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """The mean point of each occupied voxel of size `voxel_m`, in lexicographic voxel order.

    Voxel (i, j, k) holds the points with floor(p / voxel_m) = (i, j, k). Points that already
    are one mean per voxel of the same size come back unchanged (a mean of points in a voxel lies
    in that voxel).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros((0, 3))
    keys = np.floor(points / voxel_m).astype(np.int64)
    low = keys.min(axis=0)
    size = keys.max(axis=0) - low + 1
    if float(np.prod(size.astype(np.float64))) < _MAX_LINEAR_KEYS:
        # One int64 per voxel, ordered like the rows (i, j, k): a 1-D unique is ~16x faster
        # than a row-wise one (1M points: 0.13 s against 2.1 s).
        offset = keys - low
        linear = (offset[:, 0] * size[1] + offset[:, 1]) * size[2] + offset[:, 2]
        _, inverse, counts = np.unique(linear, return_inverse=True, return_counts=True)
    else:  # points spread over an absurd box (far outliers): the general, slower path
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.stack(
        [np.bincount(inverse, weights=points[:, a], minlength=len(counts)) for a in range(3)],
        axis=1,
    )
    return sums / counts[:, None]


def submap_points(observed: Iterable[np.ndarray], voxel_m: float = FRUIT_VOXEL_M) -> np.ndarray:
    """Points back-projected from several frames (one (N, 3) array each), as a fruit submap of
    `voxel_m` keeps them: one mean per occupied voxel (default: the 3 mm fruit voxel)."""
    return voxel_downsample(np.concatenate(list(observed)), voxel_m)


def fused_points(views: Iterable, voxel_m: float = FRUIT_VOXEL_M) -> np.ndarray:
    """The masked depth of `views` (each with K, T_world_camera, depth_m and mask, e.g. a
    ViewObservation) back-projected into the world and averaged per voxel: the fruit's points
    as a mapper using those views and poses would hand them to the completer."""
    return submap_points(
        back_project(view.K, view.T_world_camera, view.depth_m, view.mask) for view in views
    )
