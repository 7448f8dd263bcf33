"""CPU rendering of a scene with Open3D's RaycastingScene: exact depth, true fruit ids, shading.

The ray caster is built once per scene and the camera-frame ray directions once per camera.
Directions are scaled to z = 1 in the camera frame, so the hit distance Open3D returns (in units
of the direction's length) is directly the depth along the optical axis. Pixel (u, v) is the
integer column / row, the OpenCV convention: u = fx X / Z + cx.

Shading is a caricature of greenhouse light: sky from above, a low sun, a little light from the
camera side (robots carry flashes), glossy highlights on fruit, lighter leaf undersides, and
darker, hazier things far behind the plants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.geometry.camera import pixel_directions
from fruitmap.sequence import CameraIntrinsics
from fruitmap.synth.scene import Kind, Scene

SUN_DIRECTION = np.array([0.35, -0.45, 0.82]) / np.linalg.norm([0.35, -0.45, 0.82])
GAMMA = 1.0 / 2.2
_GAMMA_TABLE = (np.linspace(0.0, 1.0, 4096) ** GAMMA * 255.0 + 0.5).astype(np.uint8)


@dataclass
class RenderedFrame:
    depth_m: np.ndarray  # (H,W) float32 true depth along the optical axis, 0 = no surface
    fruit_ids: np.ndarray  # (H,W) uint16 true fruit id of the first surface hit, 0 = not a fruit
    kinds: np.ndarray  # (H,W) uint8 Kind of the first surface hit, 0 = nothing
    cos_incidence: np.ndarray  # (H,W) float32 |cos| of the angle between ray and surface normal
    color: np.ndarray  # (H,W,3) uint8 RGB before sensor noise


def camera_rays(camera: CameraIntrinsics) -> np.ndarray:
    """(H,W,3) camera-frame ray directions with z = 1."""
    u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    return pixel_directions(camera.K, u, v)


# Fruit gets normals interpolated over its faces (no facets in the highlights).
SMOOTH_KINDS = (Kind.FRUIT,)


def _corner_normals(part, smooth: bool) -> np.ndarray:
    """(F,3,3) shading normal at each face corner: area-weighted vertex normals, or flat."""
    triangles = part.vertices[part.faces]
    face_normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    if not smooth:
        unit = face_normals / np.maximum(np.linalg.norm(face_normals, axis=1, keepdims=True), 1e-12)
        return np.repeat(unit[:, None, :], 3, axis=1).astype(np.float32)
    vertex_normals = np.zeros_like(part.vertices)
    for corner in range(3):
        np.add.at(vertex_normals, part.faces[:, corner], face_normals)
    vertex_normals /= np.maximum(np.linalg.norm(vertex_normals, axis=1, keepdims=True), 1e-12)
    return vertex_normals[part.faces].astype(np.float32)


class Renderer:
    """Renders one scene from any camera pose."""

    def __init__(self, scene: Scene, camera: CameraIntrinsics, nthreads: int = 0):
        import open3d as o3d

        self._o3d = o3d
        self.camera = camera
        self.nthreads = nthreads
        self._raycaster = o3d.t.geometry.RaycastingScene()
        colours, kinds, fruit_ids, offsets, corner_normals = [], [], [], [], []
        self._textures = []
        total = 0
        for geometry in scene.geometries:
            part = geometry.part
            if len(part.faces) == 0:
                continue
            self._raycaster.add_triangles(
                o3d.core.Tensor(part.vertices.astype(np.float32)),
                o3d.core.Tensor(part.faces.astype(np.uint32)),
            )
            offsets.append(total)
            total += len(part.faces)
            colours.append(part.colours)
            corner_normals.append(_corner_normals(part, smooth=geometry.kind in SMOOTH_KINDS))
            kinds.append(int(geometry.kind))
            fruit_ids.append(geometry.fruit_id)
            if geometry.texture is not None:
                self._textures.append((len(offsets) - 1, geometry.texture))
        # Geometry ids are assigned 0, 1, ... in the order added; a miss gets INVALID_ID.
        self._face_colours = np.concatenate([*colours, np.zeros((1, 3), np.float32)])
        self._corner_normals = np.concatenate([*corner_normals, np.zeros((1, 3, 3), np.float32)])
        self._offsets = np.array([*offsets, total], dtype=np.int64)
        self._kinds = np.array([*kinds, 0], dtype=np.uint8)
        self._fruit_ids = np.array([*fruit_ids, 0], dtype=np.uint16)
        self._miss = len(offsets)
        self._rays_camera = camera_rays(camera).reshape(-1, 3).astype(np.float32)
        # Rotation keeps lengths: one scale per pixel turns world rays into unit directions.
        self._inverse_ray_lengths = 1.0 / np.linalg.norm(self._rays_camera, axis=1, keepdims=True)
        self._sun = SUN_DIRECTION.astype(np.float32)
        self.n_triangles = total

    def render(self, T_world_camera: np.ndarray) -> RenderedFrame:
        h, w = self.camera.height, self.camera.width
        R = np.asarray(T_world_camera[:3, :3], dtype=np.float32)
        origin = np.asarray(T_world_camera[:3, 3], dtype=np.float32)
        rays = np.empty((h * w, 6), dtype=np.float32)
        rays[:, :3] = origin
        # einsum rather than @: BLAS threads thrash on a busy 2-core machine for this shape.
        rays[:, 3:] = np.einsum("ij,kj->ik", self._rays_camera, R)
        hit = self._raycaster.cast_rays(self._o3d.core.Tensor(rays), nthreads=self.nthreads)
        t_hit = hit["t_hit"].numpy()
        geometry = hit["geometry_ids"].numpy().astype(np.int64)
        missed = ~np.isfinite(t_hit) | (geometry >= self._miss)
        geometry[missed] = self._miss
        primitive = hit["primitive_ids"].numpy().astype(np.int64)
        primitive[missed] = 0
        normals = hit["primitive_normals"].numpy()
        depth = np.where(missed, np.float32(0.0), t_hit).astype(np.float32)
        kinds = self._kinds[geometry]

        unit_dirs = rays[:, 3:] * self._inverse_ray_lengths
        signed_facing = -np.einsum("ij,ij->i", normals, unit_dirs)
        # The ray sees whichever side it hits: shade with the normal turned towards the camera.
        back = signed_facing < 0
        facing = np.abs(signed_facing)
        normals *= np.where(back, np.float32(-1.0), np.float32(1.0))[:, None]
        shade_facing = facing.copy()
        index = np.minimum(self._offsets[geometry] + primitive, len(self._face_colours) - 1)
        # Compare with plain integers: an IntEnum operand makes numpy compare object by object.
        fruit = np.flatnonzero(kinds == int(Kind.FRUIT))
        if len(fruit):
            # Fruit gets smooth normals (barycentric interpolation): facets would show in the
            # highlights. Flat normals elsewhere are cheaper and look the same on leaves.
            uv = hit["primitive_uvs"].numpy()[fruit]
            corners = self._corner_normals[index[fruit]]
            smooth = (
                corners[:, 0] * (1.0 - uv[:, :1] - uv[:, 1:])
                + corners[:, 1] * uv[:, :1]
                + corners[:, 2] * uv[:, 1:]
            )
            smooth /= np.maximum(np.linalg.norm(smooth, axis=1, keepdims=True), 1e-6)
            smooth *= np.where(back[fruit], np.float32(-1.0), np.float32(1.0))[:, None]
            normals[fruit] = smooth
            shade_facing[fruit] = np.clip(-np.einsum("ij,ij->i", smooth, unit_dirs[fruit]), 0, 1)
        albedo = self._face_colours[index]
        for geometry_id, texture in self._textures:
            on = np.flatnonzero(geometry == geometry_id)
            if len(on):
                albedo[on] = texture.lookup(origin + rays[on, 3:] * depth[on, None])
        underside = np.flatnonzero(back & (kinds == int(Kind.LEAF)))
        albedo[underside] = albedo[underside] * 1.05 + np.array([0.02, 0.03, 0.01], np.float32)

        sun = np.clip(np.einsum("ij,j->i", normals, self._sun), 0.0, None)
        light = 0.24 + 0.16 * normals[:, 2] + 0.38 * sun + 0.25 * shade_facing
        # Things deep behind the plant row sit in the canopy's shade and the greenhouse haze.
        world_y = origin[1] + rays[:, 4] * depth
        shade = np.clip((world_y - 0.15) * np.float32(1.0 / 1.2), 0.0, 1.0)
        shaded = albedo * (light * (1.0 - 0.45 * shade))[:, None] + (0.08 * shade)[:, None]
        if len(fruit):
            half = self._sun - unit_dirs[fruit]
            half /= np.linalg.norm(half, axis=1, keepdims=True)
            specular = 0.35 * np.clip(np.einsum("ij,ij->i", normals[fruit], half), 0, 1) ** 40
            specular += 0.25 * shade_facing[fruit] ** 80
            shaded[fruit] += specular[:, None]
        shaded[missed] = (0.75, 0.78, 0.8)
        # Gamma through a lookup table: a power over the whole image costs more than the rest.
        codes = (np.clip(shaded, 0.0, 1.0) * (len(_GAMMA_TABLE) - 1) + 0.5).astype(np.int32)
        color = _GAMMA_TABLE[codes]

        return RenderedFrame(
            depth_m=depth.reshape(h, w),
            fruit_ids=self._fruit_ids[geometry].reshape(h, w),
            kinds=kinds.reshape(h, w),
            cos_incidence=facing.astype(np.float32).reshape(h, w),
            color=color.reshape(h, w, 3),
        )
