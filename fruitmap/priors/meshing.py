"""A mesh from a prior and a latent: the SDF on a dense grid over ± R, then marching cubes."""

from __future__ import annotations

import numpy as np
import trimesh

from fruitmap.errors import FittingError, InvalidArgumentError
from fruitmap.priors.prior import ShapePrior

# Grid points decoded per call, to bound memory at fine resolutions.
_GRID_BLOCK = 262_144


def sdf_grid(prior: ShapePrior, latent, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(axis coordinates (G,), SDF (G,G,G) float32) on the cube ± radius bound, object frame."""
    import torch

    if not resolution_m > 0:
        raise InvalidArgumentError(
            f"resolution_m must be > 0, got {resolution_m}", reason="BAD_RESOLUTION"
        )
    radius = prior.radius_bound_m
    count = int(np.ceil(2 * radius / resolution_m)) + 1
    if count > 1024:
        raise InvalidArgumentError(
            f"resolution {resolution_m} m gives {count}^3 grid points over ± {radius} m",
            reason="BAD_RESOLUTION",
        )
    axis = -radius + resolution_m * np.arange(count)
    decoder = prior.decoder
    parameter = next(decoder.parameters())
    latent = torch.as_tensor(np.asarray(latent), dtype=parameter.dtype, device=parameter.device)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    values = np.empty(len(grid), dtype=np.float32)
    for start in range(0, len(grid), _GRID_BLOCK):
        block = torch.as_tensor(
            grid[start : start + _GRID_BLOCK], dtype=parameter.dtype, device=parameter.device
        )
        values[start : start + _GRID_BLOCK] = decoder.sdf(block, latent).cpu().numpy()
    return axis, values.reshape(count, count, count)


def mesh_from_latent(prior: ShapePrior, latent, resolution_m: float) -> trimesh.Trimesh:
    """The zero level set of D(., latent) as a closed triangle mesh, object frame, metres.

    The grid is padded by one layer of "outside" so a shape that touches the bound stays closed;
    FittingError (reason EMPTY_SHAPE) if the SDF has no zero crossing on the grid.
    """
    from skimage.measure import marching_cubes

    axis, values = sdf_grid(prior, latent, resolution_m)
    if not (values.min() < 0 < values.max()):
        raise FittingError(
            "the decoded SDF has no zero crossing inside the radius bound (no surface)",
            reason="EMPTY_SHAPE",
        )
    padded = np.pad(values, 1, constant_values=prior.clamp_distance_m)
    vertices, faces, _, _ = marching_cubes(padded, level=0.0, spacing=(resolution_m,) * 3)
    vertices += axis[0] - resolution_m
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
    if mesh.volume < 0:  # marching-cubes winding depends on the sign convention: outward normals
        mesh.invert()
    return mesh
