"""When a candidate becomes a fruit or is dropped, and when a fruit is frozen.

- Confirmation: a segmenter's false positives are one-frame blobs on leaves; a fruit is seen
  again in the next frames. A candidate is confirmed once it was matched in
  `confirm_observations` frames (its first included) within `confirm_window_frames`, else it
  is discarded with everything it integrated.
- Freezing (paper Sec. III-A): a fruit not observed for G frames is not updated any more and is
  handed to a completer. Seen again later, it is re-activated (its completion, done or not,
  is superseded) and frozen again when it leaves the view.
Frame counts are the mapper's own (frames integrated), so gaps in the robot's sequence numbers
do not shorten the window.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fruitmap.mapper.map.fruit_submap import FruitStatus, FruitSubmap
from fruitmap.mapper.map.panoptic_map import PanopticMap


@dataclass
class LifecycleEvents:
    confirmed: list[FruitSubmap] = field(default_factory=list)
    discarded: int = 0
    frozen: list[FruitSubmap] = field(default_factory=list)


def reactivate(submap: FruitSubmap) -> None:
    """A frozen or completed fruit seen again: tracked again, its completion superseded."""
    if submap.status not in (FruitStatus.CANDIDATE, FruitStatus.TRACKING):
        submap.status = FruitStatus.TRACKING
        submap.status_message = "seen again: tracking"
        submap.generation += 1  # a completion still running for the old observations is stale


def freeze(submap: FruitSubmap, message: str) -> None:
    submap.status = FruitStatus.FROZEN
    submap.status_message = message
    submap.generation += 1


def _settle_candidate(
    panoptic_map: PanopticMap, submap: FruitSubmap, expired: bool, events: LifecycleEvents
) -> None:
    """Confirms a candidate seen often enough; discards it once its window has `expired`."""
    if submap.sightings >= panoptic_map.settings.confirm_observations:
        panoptic_map.confirm(submap)
        events.confirmed.append(submap)
    elif expired:
        panoptic_map.discard(submap)
        events.discarded += 1


def tick(panoptic_map: PanopticMap, frame_count: int) -> LifecycleEvents:
    """Confirms, discards and freezes after frame `frame_count` was integrated."""
    settings = panoptic_map.settings
    events = LifecycleEvents()
    for submap in list(panoptic_map.submaps.values()):
        if submap.status is FruitStatus.CANDIDATE:
            window = frame_count - submap.first_seen + 1
            _settle_candidate(
                panoptic_map, submap, window >= settings.confirm_window_frames, events
            )
        elif submap.status is FruitStatus.TRACKING:
            missed = frame_count - submap.last_seen
            if missed >= settings.freeze_after_missed_frames:
                freeze(submap, f"not seen for {missed} frames: frozen")
                events.frozen.append(submap)
    return events


def freeze_all(panoptic_map: PanopticMap) -> LifecycleEvents:
    """At the end of a session: confirmable candidates confirmed, the rest dropped, every
    tracked fruit frozen."""
    events = LifecycleEvents()
    for submap in list(panoptic_map.submaps.values()):
        if submap.status is FruitStatus.CANDIDATE:
            _settle_candidate(panoptic_map, submap, True, events)
        if submap.status is FruitStatus.TRACKING:
            freeze(submap, "session closed: frozen")
            events.frozen.append(submap)
    return events
