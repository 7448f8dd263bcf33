"""What a fruit submap remembers of each frame that saw it, and which of them become views.

The completer's rendering terms need views: a depth crop and a mask around the fruit with the
camera of the frame (fruitmap.view_crops makes the crop). Which K views (paper: the frames
the submap was built from; default 5): the widest spread of viewing directions among the
frames with the largest masks, because views from one direction add pixels but no new
constraint on the unseen side, and small masks carry few pixels. Masks cut by the image border
and masks under a quarter of the largest are left out while enough others remain: the widest
directions are the frames where the fruit enters or leaves the image, and on a synthetic
row one such sliver (1006 px at the border, against 6000-9500 px) made a pepper's fit 5.1 mm
off instead of 1.9 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.completer.types import ViewObservation


@dataclass
class ObservationRecord:
    """One frame's view of one fruit."""

    frame_index: int
    view: ViewObservation  # the crop the completer gets (mask box plus a margin)
    mask_pixels: int
    touches_border: bool = False  # the mask reaches the image border: the fruit is cut

    @property
    def camera_position(self) -> np.ndarray:
        return self.view.T_world_camera[:3, 3]

    def nbytes(self) -> int:
        return int(self.view.depth_m.nbytes + self.view.mask.nbytes)


def keep_largest(records: list[ObservationRecord], limit: int) -> list[ObservationRecord]:
    """At most `limit` records: the largest masks (frame order kept)."""
    if len(records) <= limit:
        return records
    ranked = sorted(records, key=lambda r: (-r.mask_pixels, r.frame_index))[:limit]
    return sorted(ranked, key=lambda r: r.frame_index)


def select_views(
    records: list[ObservationRecord],
    centre_world: np.ndarray,
    count: int,
    *,
    pool_factor: int = 3,
    min_pixels: int = 50,
) -> list[ObservationRecord]:
    """Up to `count` records, in frame order: farthest-point choice of viewing directions
    (towards `centre_world`) among the `pool_factor * count` largest masks, from the largest."""
    usable = [r for r in records if r.mask_pixels >= min_pixels]
    if count <= 0 or not usable:
        return []
    largest = max(r.mask_pixels for r in usable)
    whole = [r for r in usable if not r.touches_border and r.mask_pixels >= 0.25 * largest]
    if len(whole) >= count:
        usable = whole
    pool = sorted(usable, key=lambda r: (-r.mask_pixels, r.frame_index))[: pool_factor * count]
    directions = np.array([centre_world - r.camera_position for r in pool], dtype=np.float64)
    directions /= np.maximum(np.linalg.norm(directions, axis=1, keepdims=True), 1e-12)
    chosen = [0]
    # Cosine of the smallest angle to a chosen direction, per pool member.
    nearest = directions @ directions[0]
    while len(chosen) < min(count, len(pool)):
        candidate = int(np.argmin(nearest))
        if candidate in chosen:  # every remaining direction equals a chosen one
            candidate = next(i for i in range(len(pool)) if i not in chosen)
        chosen.append(candidate)
        nearest = np.maximum(nearest, directions @ directions[candidate])
    return sorted((pool[i] for i in chosen), key=lambda r: r.frame_index)
