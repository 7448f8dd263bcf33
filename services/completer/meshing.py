"""The completed mesh: marching cubes on the SDF over +-R, decoded only near the surface.

A dense grid at 2 mm over +-8 cm is 81^3 = 531k decoder queries; most are far from the surface.
So the grid is decoded coarse to fine: first every `coarse_factor`-th node (a power of two), then,
halving the step each time, only inside the cells whose corners change sign plus `dilation_cells`
rings of neighbours. (A distance bound cannot prune more here: the priors' SDF is only a few mm
deep inside the fruit.) Nodes of the other cells keep the sign of their cell's origin, so they add
no crossing. A surface part that no node of a level straddles and that lies more than a ring away
from a straddled cell of that level (a separate blob thinner than the level's step) would be
missed; the tests compare with the dense grid. Halving level by level keeps the finest band a
few fine cells thick (mean pepper at 2 mm: 58k decoded nodes against about 95k with a single
coarse level).
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from fruitmap.completer.decoding import BoundSdf
from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.meshing import surface_mesh


def _straddled_cells(lattice: np.ndarray) -> np.ndarray:
    """Cells of a node lattice (m,m,m) -> (m-1,)*3 whose 8 corners include both signs (or 0)."""
    corner_min, corner_max = lattice.copy(), lattice.copy()
    for a in range(3):
        high = [slice(None)] * 3
        high[a] = slice(1, None)
        low = [slice(None)] * 3
        low[a] = slice(None, -1)
        corner_min = np.minimum(corner_min[tuple(low)], corner_min[tuple(high)])
        corner_max = np.maximum(corner_max[tuple(low)], corner_max[tuple(high)])
    return (corner_min <= 0.0) & (corner_max >= 0.0)


def _nodes_of_cells(cells: np.ndarray) -> np.ndarray:
    """Nodes of the twice-finer lattice (2m-1,)*3 that lie in (or on) the marked cells (m-1,)*3."""
    m = cells.shape[0] + 1
    nodes = np.zeros((2 * m - 1,) * 3, dtype=bool)
    size = 2 * (m - 1)
    for di in range(3):
        for dj in range(3):
            for dk in range(3):
                nodes[di : di + size : 2, dj : dj + size : 2, dk : dk + size : 2] |= cells
    return nodes


# At most this many grid nodes (~322^3: sweet pepper's +-8 cm at 0.5 mm). Meshing the pepper
# at 0.5 mm took 4.9 s and 1.6 GB (docs/api.md, "Limits"); the dense lattice and its masks
# grow with the node count.
MAX_GRID_NODES = 2**25


def _grid(radius_m: float, resolution_m: float, coarse_factor: int) -> tuple[int, int]:
    """(coarse step f in nodes, nodes per axis) of the grid over +-radius_m."""
    if not resolution_m > 0:
        raise InvalidArgumentError(
            f"mesh resolution must be > 0, got {resolution_m}", reason="BAD_RESOLUTION"
        )
    # The coarse step stays below R / 8 (a fruit spans several coarse cells), so that a whole
    # small fruit cannot fall between coarse nodes; a power of two, so that it halves to 1.
    limit = max(1, min(int(coarse_factor), int(radius_m / 8.0 / resolution_m)))
    f = 1 << (limit.bit_length() - 1)
    coarse_count = int(np.ceil(2 * radius_m / (resolution_m * f))) + 1
    count = (coarse_count - 1) * f + 1
    if count**3 > MAX_GRID_NODES:
        finest = math.ceil(1e5 * 2 * radius_m / (MAX_GRID_NODES ** (1 / 3) - 1 - f)) / 1e5
        raise InvalidArgumentError(
            f"mesh resolution {resolution_m} m over +-{radius_m} m needs {count}^3 grid nodes, "
            f"more than {MAX_GRID_NODES}; use {finest} m or coarser",
            reason="BAD_RESOLUTION",
        )
    return f, count


def check_resolution(radius_m: float, resolution_m: float, coarse_factor: int = 4) -> None:
    """InvalidArgumentError BAD_RESOLUTION where mesh_from_sdf would refuse this grid."""
    _grid(radius_m, resolution_m, coarse_factor)


def mesh_from_sdf(
    decoder,
    latent: np.ndarray,
    *,
    radius_m: float,
    clamp_m: float,
    resolution_m: float,
    coarse_factor: int = 4,
    dilation_cells: int = 1,
) -> trimesh.Trimesh:
    """Zero level set of the decoder's SDF for `latent` on a grid over +-radius_m (object frame)."""
    from scipy.ndimage import binary_dilation

    f, count = _grid(radius_m, resolution_m, coarse_factor)
    axis = -radius_m + resolution_m * np.arange(count)
    sdf = BoundSdf(decoder, latent)
    values = np.full((count,) * 3, np.nan)
    coarse = values[::f, ::f, ::f]  # a view: writing it fills `values`
    nodes = np.stack(np.meshgrid(axis[::f], axis[::f], axis[::f], indexing="ij"), -1)
    coarse[...] = sdf.values(nodes.reshape(-1, 3)).reshape(coarse.shape)
    if f > 1 and not _straddled_cells(coarse).any():
        # No coarse node inside: the shape may be smaller than a coarse cell. Decode densely.
        return mesh_from_sdf(
            decoder,
            latent,
            radius_m=radius_m,
            clamp_m=clamp_m,
            resolution_m=resolution_m,
            coarse_factor=1,
        )
    step = f
    while step > 1:
        half = step // 2
        # Cells whose corners change sign, and their neighbours (thin features next to the
        # surface, such as a stem cavity, that the nodes straddle without a sign change).
        refine = _straddled_cells(values[::step, ::step, ::step])
        if dilation_cells > 0:
            refine = binary_dilation(refine, iterations=dilation_cells)
        finer = values[::half, ::half, ::half]  # a view
        need = _nodes_of_cells(refine) & np.isnan(finer)
        if need.any():
            finer[need] = sdf.values(axis[np.argwhere(need) * half])
        # The rest of this level's nodes take the sign of their cell's origin (clamp distance).
        unknown = np.isnan(finer)
        origin = (np.arange(finer.shape[0]) // 2) * 2
        origin_values = finer[np.ix_(origin, origin, origin)]
        finer[unknown] = np.sign(origin_values[unknown]) * clamp_m
        step = half
    return surface_mesh(values, axis[0], resolution_m, clamp_m)
