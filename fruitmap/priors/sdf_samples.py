"""Signed-distance training samples of a watertight mesh, as DeepSDF trains on them.

Near-surface samples follow DeepSDF (Park et al., CVPR 2019, Sec. 5): points on the surface moved
by Gaussian noise at a coarse and a fine scale, which puts most of the training signal where the
zero level set is decided. Half of them move along the surface normal (sharp, well-conditioned
distances across the surface), half isotropically (also off-normal neighbourhoods). The paper
of this project adds points uniform in the object's bounding sphere so the decoder also learns
the far field it meets while rays are rendered. The signed distance is computed, never assumed
from the perturbation: Open3D's closest-point query with an inside test by ray parity
(negative inside), voted over several rays so a ray through an edge cannot flip a sign.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh

from fruitmap.errors import InvalidArgumentError

# Odd number of rays voting on inside/outside (Open3D's `nsamples`).
SIGN_VOTES = 3


def signed_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Signed distance (float32, metres, negative inside) of `points` (N, 3) to closed `mesh`."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
    )
    query = o3d.core.Tensor(np.ascontiguousarray(points, dtype=np.float32))
    return scene.compute_signed_distance(query, nsamples=SIGN_VOTES).numpy().astype(np.float32)


def sample_surface(
    mesh: trimesh.Trimesh, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """`count` points uniform by area on `mesh` and the outward normals of their faces."""
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    face = rng.choice(len(areas), size=count, p=areas / areas.sum())
    # Uniform barycentric coordinates: reflect (u, v) from the unit square into the triangle.
    u, v = rng.uniform(size=(2, count))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    triangles = np.asarray(mesh.triangles)[face]
    points = (
        triangles[:, 0]
        + u[:, None] * (triangles[:, 1] - triangles[:, 0])
        + v[:, None] * (triangles[:, 2] - triangles[:, 0])
    )
    return points, np.asarray(mesh.face_normals)[face]


def sample_in_sphere(count: int, radius_m: float, rng: np.random.Generator) -> np.ndarray:
    """`count` points uniform in the ball of `radius_m` around the origin."""
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    # Radius ~ R u^(1/3): the volume inside radius r grows as r^3.
    return directions * (radius_m * rng.uniform(size=count) ** (1.0 / 3.0))[:, None]


def sample_sdf(
    mesh: trimesh.Trimesh,
    *,
    n_surface: int,
    n_uniform: int,
    radius_m: float,
    rng: np.random.Generator,
    surface_sigmas_m: Sequence[float] = (0.0025, 0.00025),
) -> tuple[np.ndarray, np.ndarray]:
    """Training samples of `mesh` (object frame, metres): points (N, 3) and SDF (N,), float32.

    The first `n_surface` rows are near-surface points, split evenly over `surface_sigmas_m`;
    the last `n_uniform` are uniform in the sphere of `radius_m`, which must hold the mesh.
    """
    _check_arguments(mesh, n_surface, n_uniform, radius_m, surface_sigmas_m)
    counts = np.full(len(surface_sigmas_m), n_surface // len(surface_sigmas_m))
    counts[: n_surface % len(surface_sigmas_m)] += 1
    near = []
    for sigma, count in zip(surface_sigmas_m, counts, strict=True):
        points, normals = sample_surface(mesh, int(count), rng)
        along = rng.uniform(size=count) < 0.5
        offsets = rng.normal(scale=sigma, size=(count, 3))
        offsets[along] = normals[along] * rng.normal(scale=sigma, size=(int(along.sum()), 1))
        near.append(points + offsets)
    points = np.concatenate([*near, sample_in_sphere(n_uniform, radius_m, rng)], axis=0)
    points = points.astype(np.float32)
    return points, signed_distance(mesh, points)


def _check_arguments(mesh, n_surface, n_uniform, radius_m, sigmas) -> None:
    if n_surface < 0 or n_uniform < 0 or n_surface + n_uniform == 0:
        raise InvalidArgumentError(
            f"sample counts must be >= 0 and not both 0, got {n_surface=}, {n_uniform=}",
            reason="BAD_SAMPLE_COUNT",
        )
    if not len(sigmas) or any(not s > 0.0 for s in sigmas):
        raise InvalidArgumentError(
            f"surface_sigmas_m must be positive, got {tuple(sigmas)}", reason="BAD_SIGMA"
        )
    if len(mesh.faces) == 0 or not mesh.is_watertight:
        # Ray-parity signs are meaningless for an open surface.
        raise InvalidArgumentError(
            "SDF sampling needs a non-empty watertight mesh", reason="MESH_NOT_WATERTIGHT"
        )
    reach_m = float(np.linalg.norm(mesh.vertices, axis=1).max())
    if not radius_m > 0.0 or reach_m > radius_m:
        raise InvalidArgumentError(
            f"sampling sphere radius {radius_m} m must be positive and hold the mesh, which "
            f"reaches {reach_m:.4f} m from the origin",
            reason="MESH_OUTSIDE_SAMPLING_SPHERE",
        )
