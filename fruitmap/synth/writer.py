"""Writes a synthetic run as a sequence folder (fruitmap.sequence) plus its ground truth.

PNG encoding is most of the cost of a frame, and OpenCV releases the GIL while encoding, so
frames are written by a small thread pool while the next frame renders.
"""

from __future__ import annotations

import json
import shutil
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from fruitmap import sequence
from fruitmap.errors import InvalidArgumentError
from fruitmap.synth.fruits import SceneFruit

TRUE_INSTANCES_DIR = "instances_true"
MESHES_DIR = "meshes"
SYNTH_FILE = "synth.json"


class SequenceWriter:
    def __init__(self, out: str | Path, camera: sequence.CameraIntrinsics, overwrite: bool = False):
        self.out = Path(out)
        if self.out.exists() and any(self.out.iterdir()):
            if not overwrite:
                raise InvalidArgumentError(
                    f"{self.out} exists and is not empty; pass --overwrite to replace it",
                    reason="OUTPUT_EXISTS",
                )
            if not (self.out / sequence.CAMERA_FILE).is_file():
                # Only ever delete what looks like a sequence folder.
                raise InvalidArgumentError(
                    f"{self.out} is not a sequence folder; refusing to overwrite it",
                    reason="OUTPUT_EXISTS",
                )
            shutil.rmtree(self.out)
        self.camera = camera
        self.gt = self.out / sequence.GROUNDTRUTH_DIR
        (self.gt / TRUE_INSTANCES_DIR).mkdir(parents=True, exist_ok=True)
        (self.gt / MESHES_DIR).mkdir(parents=True, exist_ok=True)
        sequence.write_camera(self.out / sequence.CAMERA_FILE, camera)
        self._pool = ThreadPoolExecutor(max_workers=2)
        self._pending: list[Future] = []

    def _write_true_ids(self, index: int, fruit_ids: np.ndarray) -> None:
        import cv2

        path = self.gt / TRUE_INSTANCES_DIR / (sequence.frame_name(index) + ".png")
        if not cv2.imwrite(str(path), fruit_ids.astype(np.uint16)):
            raise InvalidArgumentError(f"could not write {path}", reason="IO_ERROR")

    def add_frame(
        self,
        index: int,
        color: np.ndarray,
        depth_m: np.ndarray,
        labels: np.ndarray,
        true_fruit_ids: np.ndarray,
    ) -> None:
        """Queue one frame's images; errors surface in `wait` or `finish`."""
        self._pending.append(
            self._pool.submit(
                sequence.write_frame_images, self.out, index, color, depth_m, labels,
                self.camera.depth_scale,
            )
        )  # fmt: skip
        self._pending.append(self._pool.submit(self._write_true_ids, index, true_fruit_ids))
        # Bound the queue so memory stays flat on long runs.
        while len(self._pending) > 8:
            self._pending.pop(0).result()

    def wait(self) -> None:
        while self._pending:
            self._pending.pop(0).result()

    def finish(
        self,
        timestamps: np.ndarray,
        T_world_camera_reported: np.ndarray,
        T_world_camera_true: np.ndarray,
        instance_classes: dict[int, str],
        fruits: list[SceneFruit],
        visible: dict[int, list[tuple[int, int]]],
        frame_labels: list[dict[int, int | None]],
        metadata: dict,
    ) -> None:
        self.wait()
        self._pool.shutdown()
        sequence.write_tum_poses(
            self.out / sequence.POSES_FILE, timestamps, T_world_camera_reported
        )
        sequence.write_tum_poses(self.gt / sequence.GT_POSES_FILE, timestamps, T_world_camera_true)
        sequence.write_instance_classes(self.out / sequence.INSTANCE_CLASSES_FILE, instance_classes)
        entries = []
        for fruit in fruits:
            mesh_name = f"{MESHES_DIR}/{fruit.id}.ply"
            fruit.mesh_world().export(self.gt / mesh_name)
            entries.append(
                {
                    "id": fruit.id,
                    "species": fruit.species,
                    "T_world_object": fruit.T_world_object.tolist(),
                    "scale": fruit.scale,
                    "mesh": mesh_name,
                    "mesh_frame": "world",
                    "centre": fruit.T_world_object[:3, 3].tolist(),
                    "extents_m": (np.asarray(fruit.mesh_object.extents) * fruit.scale).tolist(),
                    # Frames with at least one true visible pixel, and how many in each.
                    "visible_frames": [frame for frame, _ in visible.get(fruit.id, [])],
                    "visible_pixels": [count for _, count in visible.get(fruit.id, [])],
                    "touching": sorted(fruit.touching),
                    "source": fruit.source,
                }
            )
        (self.gt / sequence.GT_FRUITS_FILE).write_text(json.dumps(entries, indent=1) + "\n")
        labels_json = [{str(k): v for k, v in frame.items()} for frame in frame_labels]
        (self.gt / sequence.GT_FRAME_LABELS_FILE).write_text(json.dumps(labels_json) + "\n")
        (self.out / SYNTH_FILE).write_text(json.dumps(metadata, indent=2) + "\n")
