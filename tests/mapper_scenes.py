"""Analytic scenes for the mapper tests: balls (fruits) before a wall, exact depth, a segmenter
whose per-frame labels are shuffled, and the misses and false positives a real one makes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.geometry.camera import pixel_directions
from fruitmap.mapper.frame import MapperFrame

WIDTH, HEIGHT, FOCAL = 320, 240, 300.0
K = np.array([[FOCAL, 0.0, WIDTH / 2 - 0.3], [0.0, FOCAL, HEIGHT / 2 + 0.2], [0.0, 0.0, 1.0]])
# The camera looks along world +y from the aisle (y < 0), image x along world +x, image down
# along world -z, as the synthetic rows' camera does.
R_WORLD_CAMERA = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
CAMERA_Y, CAMERA_Z = -0.6, 1.0
WALL_Y = 0.3  # the background: a plane 0.9 m from the camera
SPECIES = "sweet_pepper"


@dataclass(frozen=True)
class Ball:
    centre: tuple[float, float, float]
    radius: float = 0.04


def camera_at(x: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R_WORLD_CAMERA
    T[:3, 3] = [x, CAMERA_Y, CAMERA_Z]
    return T


def render(
    balls: list[Ball],
    T_world_camera: np.ndarray,
    index: int,
    *,
    detected: set[int] | None = None,
    blob: tuple[int, int, int] | None = None,
    seed: int = 0,
) -> tuple[MapperFrame, dict[int, int]]:
    """Frame `index` and {ball index: its label}: depth of the balls and the wall; ball i
    labelled with a shuffled per-frame label when i is in `detected` (all by default); `blob`
    (u, v, radius px) adds a false positive on whatever lies there."""
    u, v = np.meshgrid(np.arange(WIDTH), np.arange(HEIGHT))
    rays_camera = pixel_directions(K, u, v)  # z = 1: t along the ray is the depth
    rays_world = rays_camera @ T_world_camera[:3, :3].T
    origin = T_world_camera[:3, 3]
    depth = np.full((HEIGHT, WIDTH), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        wall = (WALL_Y - origin[1]) / rays_world[..., 1]
    depth = np.where(wall > 0, wall, depth)
    owner = np.full((HEIGHT, WIDTH), -1)
    for i, ball in enumerate(balls):
        oc = origin - np.asarray(ball.centre)
        a = np.sum(rays_world * rays_world, axis=-1)
        b = 2.0 * rays_world @ oc
        c = oc @ oc - ball.radius**2
        disc = b * b - 4 * a * c
        t = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a), np.inf)
        nearer = (t > 0) & (t < depth)
        depth = np.where(nearer, t, depth)
        owner = np.where(nearer, i, owner)
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    rng = np.random.default_rng(seed * 1000 + index)
    detected = set(range(len(balls))) if detected is None else detected
    shown = [i for i in range(len(balls)) if i in detected and np.any(owner == i)]
    labels = rng.permutation(np.arange(1, len(shown) + 2))  # one spare label for a blob
    instances = np.zeros((HEIGHT, WIDTH), np.uint16)
    for ball_index, label in zip(shown, labels, strict=False):
        instances[owner == ball_index] = label
    if blob is not None:
        bu, bv, radius = blob
        instances[(u - bu) ** 2 + (v - bv) ** 2 <= radius**2] = labels[len(shown)]
    classes = {int(label): SPECIES for label in labels}
    color = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    color[..., 1] = 160
    color[owner >= 0] = (200, 30, 20)
    frame = MapperFrame(
        index, index / 15.0, K.copy(), T_world_camera, depth, instances, classes, color
    )
    return frame, {b: int(label) for b, label in zip(shown, labels, strict=False)}
