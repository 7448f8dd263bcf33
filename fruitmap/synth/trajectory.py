"""The robot's camera path: driving along the row at 15 Hz, looking at the plants, with wobble.

The camera (OpenCV frame: x right, y down, z forward) looks along world +y at the plants from
the aisle (y < 0), at a distance from the plane where the fruits hang; moving along +x, the
scene slides left in the image. Speed, distance, height and heading vary smoothly (sums of a
few slow sinusoids with random phases), as a robot on pipe rails or a cart rocks and steers.
Optional odometry drift gives the noisy poses a real robot would report, while the true poses
stay in the ground truth.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from fruitmap.synth.profiles import RowProfile

FRAME_RATE_HZ = 15.0
# Wobble amplitudes (one sigma of the sinusoid sum).
DISTANCE_WOBBLE_M = 0.015
HEIGHT_WOBBLE_M = 0.02
YAW_WOBBLE_DEG = 3.0
PITCH_WOBBLE_DEG = 1.5
ROLL_WOBBLE_DEG = 1.0
SPEED_WOBBLE = 0.15  # relative
# Odometry drift: rotation drift per metre travelled for each metre of translation drift per metre.
ROTATION_DRIFT_DEG_PER_UNIT = 50.0

# Camera axes in the world when looking straight at the row: x_c = +x, y_c = -z, z_c = +y.
R_WORLD_CAMERA_LEVEL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class RowPass:
    """The slowly varying parameters of one pass along the row."""

    speed_m_s: float
    distance_m: float
    height_m: float
    x_start_m: float


def _smooth_signal(t: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    """Zero-mean smooth random signal of standard deviation ~sigma (periods 1.5-12 s)."""
    frequencies = rng.uniform(1.0 / 12.0, 1.0 / 1.5, size=3)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=3)
    weights = rng.uniform(0.5, 1.0, size=3)
    weights *= sigma * np.sqrt(2.0) / np.linalg.norm(weights)
    return np.sum(weights * np.sin(2 * np.pi * frequencies * t[:, None] + phases), axis=1)


def draw_pass(profile: RowProfile, rng: np.random.Generator) -> RowPass:
    return RowPass(
        speed_m_s=float(rng.uniform(*profile.speed_m_s)),
        distance_m=float(rng.uniform(*profile.camera_distance_m)),
        height_m=profile.camera_height_m + float(rng.uniform(-0.03, 0.03)),
        x_start_m=0.0,
    )


def camera_path(
    row_pass: RowPass, profile: RowProfile, n_frames: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps (N,), T_world_camera (N,4,4)) for a pass along the row."""
    t = np.arange(n_frames) / FRAME_RATE_HZ
    lo, hi = profile.speed_m_s
    speed = np.clip(row_pass.speed_m_s * (1.0 + _smooth_signal(t, rng, SPEED_WOBBLE)), lo, hi)
    x = row_pass.x_start_m + np.concatenate([[0.0], np.cumsum(speed[:-1] / FRAME_RATE_HZ)])
    y = profile.fruit_plane_y_m - row_pass.distance_m + _smooth_signal(t, rng, DISTANCE_WOBBLE_M)
    z = row_pass.height_m + _smooth_signal(t, rng, HEIGHT_WOBBLE_M)
    yaw = _smooth_signal(t, rng, np.radians(YAW_WOBBLE_DEG))
    pitch = np.radians(profile.camera_pitch_deg) + _smooth_signal(
        t, rng, np.radians(PITCH_WOBBLE_DEG)
    )
    roll = _smooth_signal(t, rng, np.radians(ROLL_WOBBLE_DEG))
    # Heading about world z, pitch about the camera's x axis, roll about its optical axis.
    R_heading = Rotation.from_euler("z", yaw[:, None]).as_matrix()
    R_camera_tilt = Rotation.from_euler("xz", np.stack([pitch, roll], axis=1)).as_matrix()
    poses = np.tile(np.eye(4), (n_frames, 1, 1))
    poses[:, :3, :3] = R_heading @ R_WORLD_CAMERA_LEVEL @ R_camera_tilt
    poses[:, :3, 3] = np.stack([x, y, z], axis=1)
    return t, poses


def add_odometry_drift(
    T_world_camera: np.ndarray, drift_per_m: float, rng: np.random.Generator
) -> np.ndarray:
    """Noisy odometry: each frame-to-frame motion gets a random error, so the pose error grows
    like a random walk: about `drift_per_m` metres (1 sigma per axis) after one metre travelled,
    and ROTATION_DRIFT_DEG_PER_UNIT x drift_per_m degrees of rotation."""
    if drift_per_m <= 0.0 or len(T_world_camera) == 0:
        return T_world_camera.copy()
    noisy = [T_world_camera[0].copy()]
    rotation_sigma = np.radians(ROTATION_DRIFT_DEG_PER_UNIT * drift_per_m)
    for previous, current in itertools.pairwise(T_world_camera):
        T_previous_current = np.linalg.inv(previous) @ current
        step = np.linalg.norm(T_previous_current[:3, 3])
        noise = np.eye(4)
        # sigma ~ sqrt(step): the variances add up to drift^2 per metre travelled.
        root = np.sqrt(step)
        noise[:3, 3] = rng.normal(0.0, drift_per_m * root, size=3)
        rotvec = rng.normal(0.0, rotation_sigma * root, size=3)
        noise[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
        noisy.append(noisy[-1] @ T_previous_current @ noise)
    return np.stack(noisy)
