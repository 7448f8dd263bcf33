"""Shared by the completer service, CLI and crop tests: a tiny trained prior and a test fruit.

The prior is a real DeepSDF prior, only small (3 procedural strawberries, a 2 x 32 decoder,
150 epochs) so that it trains in under a second; the tests check the service, not the accuracy.
At 30 epochs 4 of 10 training seeds gave an empty mean shape (and every completion a
FittingError), so another machine's rounding could have broken the suite; at 150 epochs 10 of 10
seeds give a mean shape 23-28 mm tall (docs/decisions/001-portable-tests.md).
The test fruit is a 2 cm sphere seen by two analytic pinhole views, so no renderer is needed.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
from completer_support import sphere_view as analytic_sphere_view

from fruitmap.completer.types import CompletionInput, CompletionParams, ViewObservation
from fruitmap.geometry.camera import look_at

SPECIES = "strawberry"
SPHERE_RADIUS_M = 0.02
SPHERE_CENTRE = np.array([0.1, 0.0, 1.0])


# A decoder small enough to train in seconds: the tests need a prior that works, not a good one.
TINY_ARCHITECTURE = {"hidden_width": 32, "hidden_layers": 2, "skip_layer": None}


def tiny_training_config(seed: int = 0):
    """Training settings of the tests' tiny priors (a few seconds on 3 shapes)."""
    from fruitmap.priors.train import TrainingConfig

    return TrainingConfig(
        epochs=150,
        near_surface_samples=3000,
        uniform_samples=1000,
        points_per_shape=1024,
        shapes_per_batch=3,
        code_regularisation_ramp_epochs=5,
        seed=seed,
    )


def train_tiny_prior(path: Path):
    """Trains, saves and re-loads (inference state, as served) a tiny strawberry prior."""
    from fruitmap.priors.prior import ShapePrior
    from fruitmap.priors.train import train_prior
    from fruitmap.shapes.procedural import generate_fruit

    meshes = [generate_fruit(SPECIES, seed) for seed in range(3)]
    prior = train_prior(
        SPECIES,
        meshes,
        source="test: procedural strawberry seeds 0..2",
        config=tiny_training_config(int(__import__("os").environ.get("TINY_SEED", "0"))),
        architecture=TINY_ARCHITECTURE,
        progress=False,
    )
    prior.save(path)
    return ShapePrior.load(path)


def sphere_view(eye: np.ndarray, size_px: int = 64, focal_px: float = 300.0) -> ViewObservation:
    """A crop centred on the test sphere, seen from `eye`: analytic depth and mask."""
    T_world_camera = look_at(eye, SPHERE_CENTRE)
    return analytic_sphere_view(
        T_world_camera, SPHERE_CENTRE, SPHERE_RADIUS_M, size=size_px, f=focal_px
    )


BACKGROUND_BEHIND_M = 0.15


def with_background(view: ViewObservation) -> ViewObservation:
    """The sphere view with a wall BACKGROUND_BEHIND_M behind the sphere's centre (not fruit)."""
    eye = view.T_world_camera[:3, 3]
    wall_depth = np.linalg.norm(SPHERE_CENTRE - eye) + BACKGROUND_BEHIND_M
    depth = np.where(view.mask, view.depth_m, wall_depth).astype(np.float32)
    return ViewObservation(view.K, view.T_world_camera, depth, view.mask)


def sphere_input(n_points: int = 300, views: int = 2, **params) -> CompletionInput:
    """The front half of the sphere as points, seen from `views` cameras 0.3 m away."""
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(4 * n_points, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    directions = directions[directions[:, 1] < 0][:n_points]  # the side facing the cameras
    points = SPHERE_CENTRE + SPHERE_RADIUS_M * directions
    eyes = [SPHERE_CENTRE + 0.3 * np.array([np.sin(a), -np.cos(a), 0.0]) for a in (-0.3, 0.3)]
    defaults = {"max_iterations": 5, "mesh_resolution_m": 0.004}
    return CompletionInput(
        species=SPECIES,
        points_world=points,
        views=[sphere_view(eye) for eye in eyes[:views]],
        params=CompletionParams(**{**defaults, **params}),
    )


class SlowDecoder:
    """Wraps a decoder so every evaluation sleeps while `slow` is set: a deterministic way to
    make a completion outlast a deadline or a cancellation."""

    def __init__(self, decoder, delay_s: float = 0.2):
        self._decoder = decoder
        self.delay_s = delay_s
        self.slow = threading.Event()

    def _wait(self) -> None:
        if self.slow.is_set():
            time.sleep(self.delay_s)

    def sdf_and_jacobians(self, *args, **kwargs):
        self._wait()
        return self._decoder.sdf_and_jacobians(*args, **kwargs)

    def __call__(self, *args, **kwargs):
        self._wait()
        return self._decoder(*args, **kwargs)

    def __getattr__(self, name):
        attribute = getattr(self._decoder, name)
        if callable(attribute) and "sdf" in name:

            def slowed(*args, **kwargs):
                self._wait()
                return attribute(*args, **kwargs)

            return slowed
        return attribute


def write_sphere_sequence(folder: Path, instance_of_frame: list[int], width: int = 160) -> None:
    """A sequence folder whose frames see the test sphere, labelled `instance_of_frame[i]` in
    frame i (0 = the frame does not label it). Frames move along a horizontal arc."""
    from fruitmap.sequence import (
        CameraIntrinsics,
        write_camera,
        write_frame_images,
        write_instance_classes,
        write_tum_poses,
    )

    height = width * 3 // 4
    camera = CameraIntrinsics(width, height, 300.0, 300.0, width / 2 + 7.0, height / 2 - 5.0)
    folder.mkdir(parents=True, exist_ok=True)
    write_camera(folder / "camera.json", camera)
    poses = []
    for index, label in enumerate(instance_of_frame):
        angle = -0.4 + 0.8 * index / max(1, len(instance_of_frame) - 1)
        eye = SPHERE_CENTRE + (0.3 + 0.02 * index) * np.array([np.sin(angle), -np.cos(angle), 0])
        view = sphere_view(eye, size_px=width)  # square render, cut to the camera's height
        T_world_camera = view.T_world_camera
        depth = np.zeros((height, width), np.float32)
        mask = np.zeros((height, width), bool)
        top = (width - height) // 2
        depth[:] = view.depth_m[top : top + height]
        mask[:] = view.mask[top : top + height]
        # The principal point of the cut image is (width / 2, height / 2); shift the pixels so
        # that they agree with the camera's off-centre principal point.
        shift = (int(camera.cx - width / 2), int(camera.cy - height / 2))
        depth = np.roll(depth, shift[::-1], axis=(0, 1))
        mask = np.roll(mask, shift[::-1], axis=(0, 1))
        instances = np.where(mask, label, 0).astype(np.uint16)
        write_frame_images(folder, index, np.zeros((height, width, 3), np.uint8), depth, instances)
        poses.append(T_world_camera)
    write_tum_poses(folder / "poses.txt", np.arange(len(poses)) / 15.0, np.array(poses))
    labels = {label for label in instance_of_frame if label}
    write_instance_classes(folder / "instances.json", {label: SPECIES for label in labels})


def png_header_only(width: int, height: int) -> bytes:
    """A PNG signature and IHDR chunk (16-bit grey) declaring width x height, without pixels."""
    import struct
    import zlib

    from fruitmap.rpc.image_header import PNG_SIGNATURE

    ihdr = b"IHDR" + struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    return PNG_SIGNATURE + struct.pack(">I", 13) + ihdr + struct.pack(">I", zlib.crc32(ihdr))
