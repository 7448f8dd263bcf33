"""CPU preview rendering of meshes: Open3D ray casting with Lambert shading (no display needed)."""

from __future__ import annotations

import numpy as np
import trimesh


def render_mesh(
    mesh: trimesh.Trimesh,
    *,
    size_px: int = 256,
    elevation_deg: float = 20.0,
    azimuth_deg: float = 30.0,
    color: tuple[float, float, float] = (0.8, 0.2, 0.1),
    half_width_m: float | None = None,
) -> np.ndarray:
    """An RGB float image (H, W, 3) in [0, 1] of `mesh` seen orthographically from a direction
    given by elevation above the xy plane and azimuth about +z; object +z is image up.

    `half_width_m` fixes the half size of the view (same scale for several meshes); by default
    it fits the mesh.
    """
    import open3d as o3d

    vertices = np.asarray(mesh.vertices, dtype=np.float32)
    faces = np.asarray(mesh.faces, dtype=np.uint32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices), o3d.core.Tensor(faces))

    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    view_dir = -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross(view_dir, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, view_dir)
    if half_width_m is None:
        half_width_m = 1.1 * float(np.linalg.norm(vertices, axis=1).max())
    s = np.linspace(-half_width_m, half_width_m, size_px)
    u, v = np.meshgrid(s, -s)
    origins = (u[..., None] * right + v[..., None] * up - 4.0 * half_width_m * view_dir).reshape(
        -1, 3
    )
    directions = np.broadcast_to(view_dir, origins.shape)
    rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
    hits = scene.cast_rays(o3d.core.Tensor(rays))
    hit = np.isfinite(hits["t_hit"].numpy())
    normals = hits["primitive_normals"].numpy()

    # Light from the upper left of the viewer; ambient keeps the grooves readable.
    light = -view_dir + 0.6 * up - 0.4 * right
    light /= np.linalg.norm(light)
    lambert = np.clip(np.abs(normals @ light), 0.0, 1.0)
    shade = 0.25 + 0.75 * lambert
    image = np.ones((size_px * size_px, 3))
    image[hit] = shade[hit, None] * np.asarray(color)[None, :]
    return image.reshape(size_px, size_px, 3)
