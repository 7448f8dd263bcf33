"""Pinhole camera geometry, in the one pixel convention the whole project uses.

Convention (OpenCV's, and the sequence folder's): integer pixel coordinates (u, v) are pixel
CENTRES, so pixel (u, v) looks along the camera-frame direction ((u - cx) / fx, (v - cy) / fy, 1).
The synthetic renderer, the completer's ray sampling and every back-projection use these
functions so that a point rendered into a pixel back-projects onto itself.
"""

from __future__ import annotations

import numpy as np


def pixel_directions(K: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 3) camera-frame directions with z = 1 through pixel centres (u, v)."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)


def back_project(
    K: np.ndarray, T_world_camera: np.ndarray, depth_m: np.ndarray, mask: np.ndarray | None = None
) -> np.ndarray:
    """(N, 3) world points of the pixels of `depth_m` (depth along z) that are in `mask` and > 0."""
    valid = depth_m > 0
    if mask is not None:
        valid &= np.asarray(mask, dtype=bool)
    v, u = np.nonzero(valid)
    points_camera = pixel_directions(K, u, v) * depth_m[v, u][:, None].astype(np.float64)
    return points_camera @ T_world_camera[:3, :3].T + T_world_camera[:3, 3]


def project(K: np.ndarray, T_camera_world: np.ndarray, points_world: np.ndarray):
    """Pixel coordinates (N, 2) and depths (N,) of world points (OpenCV convention)."""
    points_camera = points_world @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
    z = points_camera[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * points_camera[:, 0] / z + K[0, 2]
        v = K[1, 1] * points_camera[:, 1] / z + K[1, 2]
    return np.stack([u, v], axis=1), z


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_world_camera of an OpenCV camera at `eye` looking at `target`, world z up.

    The image x axis stays horizontal, so image "up" points towards world +z.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = (np.asarray(target, dtype=np.float64) - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T
