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

    FittingError (reason EMPTY_SHAPE) if the SDF has no zero crossing on the grid.
    """
    axis, values = sdf_grid(prior, latent, resolution_m)
    return surface_mesh(values, axis[0], resolution_m, prior.clamp_distance_m)


def surface_mesh(
    values: np.ndarray, origin_m: float | np.ndarray, resolution_m: float, clamp_m: float
) -> trimesh.Trimesh:
    """Marching cubes of an SDF grid (Gx,Gy,Gz) whose node (0,0,0) is at origin_m (a scalar for
    all three axes, or one per axis), object frame.

    The grid is padded by one layer of "outside" so a shape that touches the bound stays closed.
    Values within 1e-3 of a grid step of zero are pushed to +-1e-3 step first: a node exactly
    on the surface puts several vertices at (almost) the same place, and once a mesh is moved
    to the world and stored as float32 they coincide and the mesh is no longer watertight
    (seen once in the demo). The surface moves by at most ~1e-3 of a step.
    """
    from skimage.measure import marching_cubes

    if not (values.min() < 0 < values.max()):
        raise FittingError(
            "the SDF has no zero crossing inside the radius bound (no surface)",
            reason="EMPTY_SHAPE",
        )
    values = np.array(values, dtype=np.float64)
    delta = 1e-3 * resolution_m
    near_zero = np.abs(values) < delta
    values[near_zero] = np.where(values[near_zero] < 0.0, -delta, delta)
    padded = np.pad(values, 1, constant_values=clamp_m)
    vertices, faces, _, _ = marching_cubes(padded, level=0.0, spacing=(resolution_m,) * 3)
    vertices += origin_m - resolution_m
    # scikit-image's default gradient direction ("descent") winds the faces so that, with the
    # SDF negative inside, the normals point outwards (the tests check the volume's sign).
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
