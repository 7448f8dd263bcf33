"""The perfect tracker: associates detections through the ground truth's label table.

Synthetic sequences record, per frame, which true fruit each segmenter label is
(groundtruth/frame_labels.json; None for a false-positive blob). With it the map makes no
association error, so an evaluation that runs the same row through both trackers shows what
tracking costs. Everything else (masks, depth noise, TSDF, lifecycle) is the robot's.
"""

from __future__ import annotations

from fruitmap.mapper.tracking.association import Association
from fruitmap.mapper.tracking.projective_iou import Match


class GroundTruthTracker:
    renders_targets = False  # it needs every submap's true id, not their surfaces

    def __init__(self, frame_labels: list[dict[int, int | None]]):
        self._frame_labels = frame_labels

    def associate(self, frame, detections, targets) -> Association:
        labels = self._frame_labels[frame.index] if frame.index < len(self._frame_labels) else {}
        by_truth = {t.groundtruth_id: t for t in targets if t.groundtruth_id is not None}
        matches, unmatched = [], []
        for detection in detections:
            truth = labels.get(detection.label)
            if truth is None:
                continue  # a false positive: never a fruit
            target = by_truth.get(truth)
            if target is None:
                unmatched.append((detection, truth))
            else:
                matches.append(Match(detection.label, target.submap_id, 1.0, 0.0))
        return Association(matches, unmatched)
