"""What a tracker tells the map about one frame, and the two trackers behind one interface.

The map asks `associate(frame, detections, targets)`: which detections are which submaps, and
which unmatched detections may start a new submap (with the true fruit id when the tracker
knows it). The projective tracker (the paper's) decides from geometry; the ground-truth tracker
(synthetic data only) from the true labels, as the "perfect tracker" of evaluations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from fruitmap.mapper.tracking.detections import Detection
from fruitmap.mapper.tracking.projective_iou import Match, ProjectiveIouTracker, TrackTarget


@dataclass
class Association:
    matches: list[Match]
    # Unmatched detections that may start a submap, each with its true fruit id (or None).
    unmatched: list[tuple[Detection, int | None]] = field(default_factory=list)


class Tracker(Protocol):
    # True when the tracker looks at the targets' surfaces (only those near the view are given).
    renders_targets: bool

    def associate(
        self, frame, detections: list[Detection], targets: list[TrackTarget]
    ) -> Association: ...


class ProjectiveTracking:
    """The paper's association: rendered submaps against the segmenter's masks."""

    renders_targets = True

    def __init__(self, tracker: ProjectiveIouTracker):
        self._tracker = tracker

    def associate(self, frame, detections, targets) -> Association:
        matches = self._tracker.associate(
            detections, targets, frame.depth_m, frame.K, frame.T_world_camera
        )
        matched = {match.label for match in matches}
        return Association(matches, [(d, None) for d in detections if d.label not in matched])
