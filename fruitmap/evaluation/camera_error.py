"""A completion input as a robot whose camera poses are off would have produced it.

Each view's camera is moved by `error_m` in a seeded random direction, and the points are
fused again from the views' depth and masks with the moved poses, as a mapper using those
poses would (3 mm voxel means). Used to test the completer's checks against pose errors
(`studies/completer_camera_error_study.py`, decision 016).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fruitmap.completer.types import CompletionInput, ViewObservation
from fruitmap.geometry.voxel_average import fused_points


def with_camera_error(inp: CompletionInput, error_m: float, seed: int) -> CompletionInput:
    """`inp` with every view's T_world_camera translated by `error_m` (m) and the points
    re-fused from the moved views."""
    rng = np.random.default_rng(seed)
    views = []
    for view in inp.views:
        T_world_camera = np.array(view.T_world_camera, dtype=np.float64)
        step = rng.normal(size=3)
        T_world_camera[:3, 3] += error_m * step / np.linalg.norm(step)
        views.append(ViewObservation(view.K, T_world_camera, view.depth_m, view.mask))
    return dataclasses.replace(inp, views=views, points_world=fused_points(views))
