"""The completed mesh: marching cubes on the SDF over +-R, decoded only near the surface.

A dense grid at 2 mm over +-8 cm is 81^3 = 531k decoder queries; most are far from the surface.
So the grid is decoded coarsely first (every `coarse_factor`-th node), and only the coarse cells
whose corners change sign, plus `dilation_cells` rings of neighbours, are decoded finely. (A
distance bound cannot prune more here: the priors' SDF is only a few mm deep inside the fruit.)
Fine nodes of the other cells keep their coarse cell's sign, so they add no crossing. A surface
part that no coarse node straddles and that lies more than a ring away from a straddled cell (a
separate blob thinner than the coarse step) would be missed; the tests compare with the dense
grid.
"""

from __future__ import annotations

import numpy as np
import trimesh

from fruitmap.completer.decoding import evaluate_sdf_values
from fruitmap.errors import FittingError, InvalidArgumentError


def _dilate_up(mask: np.ndarray) -> np.ndarray:
    """Each marked cell-origin node also marks its +1 neighbours (the cell's far corners)."""
    out = mask.copy()
    for axis in range(3):
        shifted = np.zeros_like(out)
        index = [slice(None)] * 3
        source = [slice(None)] * 3
        index[axis], source[axis] = slice(1, None), slice(None, -1)
        shifted[tuple(index)] = out[tuple(source)]
        out |= shifted
    return out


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
    from skimage.measure import marching_cubes

    if not resolution_m > 0:
        raise InvalidArgumentError(
            f"mesh resolution must be > 0, got {resolution_m}", reason="BAD_RESOLUTION"
        )
    # The coarse step stays below R / 8 (a fruit spans several coarse cells), so that a whole
    # small fruit cannot fall between coarse nodes.
    f = max(1, min(int(coarse_factor), int(radius_m / 8.0 / resolution_m)))
    coarse_count = int(np.ceil(2 * radius_m / (resolution_m * f))) + 1
    count = (coarse_count - 1) * f + 1
    if count > 1024:
        raise InvalidArgumentError(
            f"mesh resolution {resolution_m} m needs {count}^3 grid nodes", reason="BAD_RESOLUTION"
        )
    axis = -radius_m + resolution_m * np.arange(count)
    coarse_axis = axis[::f]
    coarse_nodes = np.stack(np.meshgrid(coarse_axis, coarse_axis, coarse_axis, indexing="ij"), -1)
    coarse = evaluate_sdf_values(decoder, coarse_nodes.reshape(-1, 3), latent)
    coarse = coarse.reshape((coarse_count,) * 3)

    # Cells whose corners change sign, and their neighbours (thin features next to the surface,
    # such as a stem cavity, that the coarse nodes straddle without a sign change).
    corner_min, corner_max = coarse.copy(), coarse.copy()
    for a in range(3):
        high = [slice(None)] * 3
        high[a] = slice(1, None)
        low = [slice(None)] * 3
        low[a] = slice(None, -1)
        corner_min = np.minimum(corner_min[tuple(low)], corner_min[tuple(high)])
        corner_max = np.maximum(corner_max[tuple(low)], corner_max[tuple(high)])
    straddled = (corner_min <= 0.0) & (corner_max >= 0.0)
    if not straddled.any() and f > 1:
        # No coarse node inside: the shape may be smaller than a coarse cell. Decode densely.
        return mesh_from_sdf(
            decoder,
            latent,
            radius_m=radius_m,
            clamp_m=clamp_m,
            resolution_m=resolution_m,
            coarse_factor=1,
        )
    refine = binary_dilation(straddled, iterations=dilation_cells)
    fine_mask = np.repeat(np.repeat(np.repeat(refine, f, 0), f, 1), f, 2)
    fine_mask = np.pad(fine_mask, ((0, 1),) * 3)
    fine_mask = _dilate_up(fine_mask)

    # Fill every node with its coarse cell's sign at the clamp distance, then decode near the
    # surface.
    node_cell = np.minimum(np.arange(count) // f, coarse_count - 1)
    values = np.sign(coarse[np.ix_(node_cell, node_cell, node_cell)]) * clamp_m
    nodes = np.argwhere(fine_mask)
    if len(nodes):
        values[fine_mask] = evaluate_sdf_values(decoder, axis[nodes], latent)
    if not (values.min() < 0.0 < values.max()):
        raise FittingError(
            "the fitted SDF has no zero crossing inside the radius bound (no surface)",
            reason="EMPTY_SHAPE",
        )
    padded = np.pad(values, 1, constant_values=clamp_m)
    vertices, faces, _, _ = marching_cubes(padded, level=0.0, spacing=(resolution_m,) * 3)
    vertices += axis[0] - resolution_m
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
    if mesh.volume < 0:  # outward normals whatever the winding convention of marching cubes
        mesh.invert()
    return mesh
