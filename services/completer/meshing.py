"""The completed mesh: marching cubes on the SDF over +-R, decoded only near the surface.

A dense grid at 2 mm over +-8 cm is 81^3 = 531k decoder queries; most are far from the surface.
So the grid is decoded coarse to fine: first every `coarse_factor`-th node (a power of two), then,
halving the step each time, only inside the cells whose corners change sign plus `dilation_cells`
rings of neighbours. A ring cell is refined only where its corners' SDF values allow a zero inside
it: the SDF changes at most by the distance (with the tracer's safety factor, rendering.py), so a
cell with a corner whose |SDF| exceeds LIPSCHITZ_FACTOR x the cell's diagonal holds no surface.
This drops the ring's cells on the free side; inside the fruit the priors' SDF is only a few mm
deep, so the inner ring stays. Nodes of the other cells keep the sign of their cell's origin, so
they add no crossing. A surface part that no node of a level straddles and that lies more than a
ring away from a straddled cell of that level (a separate blob thinner than the level's step)
would be missed; the tests compare with the dense grid. Halving level by level keeps the finest
band a few fine cells thick (mean pepper at 2 mm: 45k decoded nodes; 56k without the distance
test, about 95k with a single coarse level). Below the coarse level all bookkeeping and the
marching cubes run on the box around the surface only (decision 029).
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from fruitmap.completer.decoding import BoundSdf
from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.meshing import surface_mesh


def _over_corners(lattice: np.ndarray, reduce) -> np.ndarray:
    """`reduce` (np.minimum, np.maximum) over each cell's 8 corners: (m,m,m) -> (m-1,)*3."""
    for a in range(3):
        high = [slice(None)] * 3
        high[a] = slice(1, None)
        low = [slice(None)] * 3
        low[a] = slice(None, -1)
        lattice = reduce(lattice[tuple(low)], lattice[tuple(high)])
    return lattice


def _straddled_cells(lattice: np.ndarray) -> np.ndarray:
    """Cells of a node lattice (m,m,m) -> (m-1,)*3 whose 8 corners include both signs (or 0)."""
    return (_over_corners(lattice, np.minimum) <= 0.0) & (_over_corners(lattice, np.maximum) >= 0.0)


def _corner_max_abs(lattice: np.ndarray) -> np.ndarray:
    """Largest |value| over each cell's 8 corners: (m,m,m) nodes -> (m-1,)*3 cells."""
    return _over_corners(np.abs(lattice), np.maximum)


# A cell may hold the zero level only if every corner's |SDF| is within this factor of the
# cell's diagonal: 1 / 0.9, the ray tracer's bound on how fast the learned SDF changes.
LIPSCHITZ_FACTOR = 1.0 / 0.9


def _nodes_of_cells(cells: np.ndarray) -> np.ndarray:
    """Nodes of the twice-finer lattice (2m-1 per axis) that lie in (or on) the marked cells
    (m-1 per axis)."""
    size = tuple(2 * c for c in cells.shape)
    nodes = np.zeros(tuple(s + 1 for s in size), dtype=bool)
    for di in range(3):
        for dj in range(3):
            for dk in range(3):
                nodes[di : di + size[0] : 2, dj : dj + size[1] : 2, dk : dk + size[2] : 2] |= cells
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


def _cells_to_refine(level: np.ndarray, dilation_cells: int, diagonal_m: float) -> np.ndarray:
    """Cells of a node lattice to decode finer: those whose corners change sign, and those of
    their rings whose corners allow a zero inside (thin features next to the surface, such as a
    stem cavity, that the nodes straddle without a sign change)."""
    from scipy.ndimage import binary_dilation

    refine = _straddled_cells(level)
    if dilation_cells > 0:
        ring = binary_dilation(refine, iterations=dilation_cells) & ~refine
        refine |= ring & (_corner_max_abs(level) <= LIPSCHITZ_FACTOR * diagonal_m)
    return refine


def _surface_box(refine: np.ndarray, step: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(first, last) node index per axis of the box around the cells to refine (at `step`
    nodes a cell), widened by one cell and clipped to the grid: the surface lies inside it, and
    every node outside it is outside the shape."""
    cells = np.argwhere(refine)
    first = np.maximum((cells.min(axis=0) - 1) * step, 0)
    last = np.minimum((cells.max(axis=0) + 2) * step, count - 1)
    return first, last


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
    """Zero level set of the decoder's SDF for `latent` on a grid over +-radius_m (object frame).

    After the coarse level every step works in the box around the surface only (the cells the
    coarse level refines, one cell wider); the nodes outside it are outside the shape and add
    no crossing, so marching cubes on the box gives the mesh of the whole grid."""
    f, count = _grid(radius_m, resolution_m, coarse_factor)
    axis = -radius_m + resolution_m * np.arange(count)
    sdf = BoundSdf(decoder, latent)
    nodes = np.stack(np.meshgrid(axis[::f], axis[::f], axis[::f], indexing="ij"), -1)
    coarse = sdf.values(nodes.reshape(-1, 3)).reshape(nodes.shape[:3])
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
    if f == 1:
        return surface_mesh(coarse, axis[0], resolution_m, clamp_m)
    refine = _cells_to_refine(coarse, dilation_cells, math.sqrt(3.0) * f * resolution_m)
    first, last = _surface_box(refine, f, count)
    values = np.full(tuple(last - first + 1), np.nan)  # the box's nodes; first is a multiple of f
    c0, c1 = first // f, last // f + 1
    values[::f, ::f, ::f] = coarse[c0[0] : c1[0], c0[1] : c1[1], c0[2] : c1[2]]
    step = f
    while step > 1:
        half = step // 2
        level = values[::step, ::step, ::step]
        refine = _cells_to_refine(level, dilation_cells, math.sqrt(3.0) * step * resolution_m)
        finer = values[::half, ::half, ::half]  # a view
        need = _nodes_of_cells(refine) & np.isnan(finer)
        if need.any():
            finer[need] = sdf.values(axis[first + np.argwhere(need) * half])
        # The rest of this level's nodes take the sign of their cell's origin (clamp distance).
        unknown = np.isnan(finer)
        origin_values = finer[np.ix_(*[(np.arange(n) // 2) * 2 for n in finer.shape])]
        finer[unknown] = np.sign(origin_values[unknown]) * clamp_m
        step = half
    return surface_mesh(values, axis[first], resolution_m, clamp_m)
