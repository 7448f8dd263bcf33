"""A fruit's observations gathered with the ground-truth association (synthetic data only).

Until the mapper tracks instances itself, the demo and evaluations need each fruit's points and
views. This module gathers them as a perfect tracker would: through groundtruth/frame_labels.json
(segmenter label -> true fruit id per frame). Everything else is what a robot would have: the
noisy depth and the segmenter's imperfect masks. Points are the back-projected mask pixels of
every frame that saw the fruit, reduced to one mean per 3 mm voxel (what a 3 mm submap keeps).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fruitmap.completer.types import ViewObservation
from fruitmap.errors import NotFoundError
from fruitmap.geometry.camera import back_project
from fruitmap.geometry.voxel_average import submap_points
from fruitmap.map_resolution import FRUIT_VOXEL_M
from fruitmap.sequence import Sequence
from fruitmap.view_crops import DEFAULT_MAX_VIEWS, views_from_sequence


@dataclass
class FruitObservations:
    fruit_id: int
    points_world: np.ndarray  # (N, 3)
    frames: list[int]  # frames whose masks held the fruit


def gather_points(
    folder: str | Path, voxel_m: float = FRUIT_VOXEL_M
) -> dict[int, FruitObservations]:
    """Per true fruit id, its voxel-downsampled points over the whole sequence (one pass)."""
    sequence = Sequence(folder)
    groundtruth = sequence.groundtruth
    if groundtruth is None or groundtruth.frame_labels is None:
        raise NotFoundError(
            f"{folder}: needs groundtruth/frame_labels.json (synthetic data)",
            reason="NO_GROUNDTRUTH",
        )
    K = sequence.camera.K
    points: dict[int, list[np.ndarray]] = {}
    frames: dict[int, list[int]] = {}
    for frame, labels in zip(sequence, groundtruth.frame_labels, strict=True):
        for label, fruit_id in labels.items():
            if fruit_id is None:
                continue  # a false-positive blob of the segmenter
            observed = back_project(
                K, frame.T_world_camera, frame.depth_m, frame.instances == label
            )
            if len(observed):
                points.setdefault(fruit_id, []).append(observed)
                frames.setdefault(fruit_id, []).append(frame.index)
    return {
        fruit_id: FruitObservations(fruit_id, submap_points(chunks, voxel_m), frames[fruit_id])
        for fruit_id, chunks in points.items()
    }


def fruit_views(
    folder: str | Path, fruit_id: int, max_views: int = DEFAULT_MAX_VIEWS
) -> list[ViewObservation]:
    """The cropped views of the frames with the fruit's largest masks."""
    return views_from_sequence(folder, fruit_id, max_views=max_views, use_groundtruth_ids=True)
