"""Views of one fruit for the completer: full frames cropped to the fruit's padded mask box.

The completer's rendering terms sample foreground pixels (inside the fruit's mask) and
background pixels (around it), so a crop must hold the mask and a margin of its surroundings;
everything farther away only costs bytes. The margin is proportional to the box, with a floor:
`padding = max(MIN_PADDING_PX, PADDING_FRACTION * longest box side)`. A quarter of the box gives
background pixels where a silhouette that grows too large would land, and the 12 px floor keeps
a margin for small or distant fruit. The crop is clipped to the image; the intrinsics follow
the crop (cx - x0, cy - y0).

The completer crops every view it is given the same way before anything else
(`cropped_for_completion`), so a full frame costs what its crop costs: a 1920 x 1080 frame of a
fruit 1.4 m away becomes the same few thousand pixels a 640 x 480 frame of it would. Re-cropping
a crop made here gives the crop back unchanged.

`views_from_sequence` is the reader behind `fruitmap complete --views SEQ --instance ID`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fruitmap.completer.types import ViewObservation
from fruitmap.errors import InvalidArgumentError, NotFoundError

MIN_PADDING_PX = 12
PADDING_FRACTION = 0.25
# Masks smaller than this are slivers at the image border or behind leaves: little information.
DEFAULT_MIN_MASK_PX = 50
DEFAULT_MAX_VIEWS = 5


def padding_px(box_width: int, box_height: int) -> int:
    """The margin added on each side of a mask box of this size."""
    return max(MIN_PADDING_PX, int(np.ceil(PADDING_FRACTION * max(box_width, box_height))))


def crop_view(
    K: np.ndarray,
    T_world_camera: np.ndarray,
    depth_m: np.ndarray,
    mask: np.ndarray,
    *,
    padding: int | None = None,
) -> ViewObservation:
    """The view of a full frame cropped to the padded bounding box of `mask` (H x W, bool).

    `padding` overrides the proportional margin (pixels on each side).
    """
    mask = np.asarray(mask, dtype=bool)
    depth_m = np.asarray(depth_m, dtype=np.float32)
    if mask.shape != depth_m.shape or mask.ndim != 2:
        raise InvalidArgumentError(
            f"mask {mask.shape} and depth {depth_m.shape} must be the same H x W",
            reason="SIZE_MISMATCH",
        )
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        raise InvalidArgumentError("the mask has no pixel to crop around", reason="EMPTY_MASK")
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    pad = padding_px(x1 - x0, y1 - y0) if padding is None else int(padding)
    height, width = mask.shape
    y0, y1 = max(0, y0 - pad), min(height, y1 + pad)
    x0, x1 = max(0, x0 - pad), min(width, x1 + pad)
    K_crop = np.array(K, dtype=np.float64, copy=True)
    K_crop[0, 2] -= x0
    K_crop[1, 2] -= y0
    return ViewObservation(
        K=K_crop,
        T_world_camera=np.array(T_world_camera, dtype=np.float64, copy=True),
        depth_m=depth_m[y0:y1, x0:x1].copy(),
        mask=mask[y0:y1, x0:x1].copy(),
    )


def cropped_for_completion(view: ViewObservation, min_padding_px: int) -> ViewObservation:
    """`view` cropped to its padded mask box, the margin at least `min_padding_px` (the
    completer's background-ray margin, so no background ray is lost); a view with an empty
    mask, or one the crop would not shrink, is returned as it is."""
    return cropped_around(view, np.zeros((0, 3)), min_padding_px)


def cropped_around(
    view: ViewObservation, points_world: np.ndarray, min_padding_px: int
) -> ViewObservation:
    """`view` cropped to the padded box that holds its mask and the projection of
    `points_world` (e.g. a completed mesh's vertices), for checks of those points against the
    view: a full frame then costs what the region the points reach costs, and evidence about
    them is kept however far they reach beyond the mask. A view it would not shrink, or one
    with neither a mask pixel nor a point in front of it, is returned as it is."""
    from fruitmap.geometry import sim3
    from fruitmap.geometry.camera import project

    mask = np.asarray(view.mask, dtype=bool)
    height, width = mask.shape
    rows = list(np.flatnonzero(mask.any(axis=1)))
    cols = list(np.flatnonzero(mask.any(axis=0)))
    if len(points_world):
        T_camera_world = sim3.inverse(np.asarray(view.T_world_camera, dtype=np.float64))
        uv, z = project(np.asarray(view.K, dtype=np.float64), T_camera_world, points_world)
        uv = uv[(z > 0) & np.isfinite(uv).all(axis=1)]
        if len(uv):
            cols += [int(np.floor(uv[:, 0].min())), int(np.ceil(uv[:, 0].max()))]
            rows += [int(np.floor(uv[:, 1].min())), int(np.ceil(uv[:, 1].max()))]
    if not rows or not cols:
        return view
    y0, y1 = max(min(rows), 0), min(max(rows) + 1, height)
    x0, x1 = max(min(cols), 0), min(max(cols) + 1, width)
    if y0 >= y1 or x0 >= x1:
        return view  # everything projects outside the image: nothing to crop around
    pad = max(padding_px(x1 - x0, y1 - y0), int(min_padding_px))
    y0, y1, x0, x1 = max(0, y0 - pad), min(height, y1 + pad), max(0, x0 - pad), min(width, x1 + pad)
    if (y0, y1, x0, x1) == (0, height, 0, width):
        return view
    K_crop = np.array(view.K, dtype=np.float64, copy=True)
    K_crop[0, 2] -= x0
    K_crop[1, 2] -= y0
    return ViewObservation(
        K=K_crop,
        T_world_camera=np.array(view.T_world_camera, dtype=np.float64, copy=True),
        depth_m=np.asarray(view.depth_m)[y0:y1, x0:x1],
        mask=mask[y0:y1, x0:x1],
    )


def _instance_image(sequence, index: int) -> np.ndarray:
    import cv2

    from fruitmap.sequence import INSTANCES_DIR, frame_name

    path = Path(sequence.folder) / INSTANCES_DIR / (frame_name(index) + ".png")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2:
        raise InvalidArgumentError(f"{path}: missing or not a 1-channel PNG", reason="BAD_SEQUENCE")
    return image


def _tracked_labels(sequence, fruit_id: int, tracking_file) -> list[int | None]:
    """Per frame, the label a `fruitmap run` integrated into map fruit `fruit_id`."""
    import json

    try:
        fruits = json.loads(Path(tracking_file).read_text())["fruits"]
        if not isinstance(fruits, dict):
            raise TypeError("'fruits' is not an object")
    except (OSError, ValueError, TypeError, KeyError) as error:
        raise InvalidArgumentError(
            f"{tracking_file}: not a run's tracking.json ({error!r})", reason="BAD_TRACKING"
        ) from None
    if str(fruit_id) not in fruits:
        raise NotFoundError(
            f"{tracking_file}: no map fruit {fruit_id}", reason="INSTANCE_NOT_FOUND"
        )
    pairs = fruits[str(fruit_id)]
    labels: list[int | None] = [None] * len(sequence)
    for frame, label in pairs:
        if 0 <= int(frame) < len(labels):
            labels[int(frame)] = int(label)
    return labels


def _frame_labels(
    sequence, instance_id: int, use_groundtruth_ids: bool, tracking_file=None
) -> list[int | None]:
    """Per frame, the label whose pixels are the fruit (None where the frame lacks it)."""
    if tracking_file is not None:
        return _tracked_labels(sequence, instance_id, tracking_file)
    if not use_groundtruth_ids:
        return [instance_id] * len(sequence)
    groundtruth = sequence.groundtruth
    if groundtruth is None or groundtruth.frame_labels is None:
        raise NotFoundError(
            f"{sequence.folder}: no groundtruth/frame_labels.json to map fruit ids to labels",
            reason="NO_GROUNDTRUTH",
        )
    labels: list[int | None] = []
    for frame in groundtruth.frame_labels:
        matches = [label for label, fruit in frame.items() if fruit == instance_id]
        labels.append(matches[0] if matches else None)
    return labels


def views_from_sequence(
    folder: str | Path,
    instance_id: int,
    *,
    max_views: int = DEFAULT_MAX_VIEWS,
    min_mask_px: int = DEFAULT_MIN_MASK_PX,
    use_groundtruth_ids: bool = False,
    tracking_file: str | Path | None = None,
) -> list[ViewObservation]:
    """Cropped views of the frames of sequence `folder` that saw instance `instance_id`.

    A frame saw the fruit when its instance image has at least `min_mask_px` pixels equal to
    `instance_id` (the contract of `fruitmap complete`). The `max_views` frames with the largest
    masks are kept, in frame order. Caveat: a segmenter labels instances per frame, so the same
    fruit may carry different labels in different frames (our synthetic sequences do this); with
    `use_groundtruth_ids` the id is a TRUE fruit id, mapped to each frame's label through
    groundtruth/frame_labels.json (synthetic data only); with `tracking_file` (a `fruitmap
    run`'s tracking.json) it is a MAP fruit id, mapped to the label it had in each frame.
    NotFoundError when no frame qualifies.
    """
    from fruitmap.sequence import Sequence

    if max_views < 1:
        raise InvalidArgumentError(f"max_views must be >= 1, got {max_views}", reason="BAD_ARG")
    sequence = Sequence(folder)
    labels = _frame_labels(sequence, instance_id, use_groundtruth_ids, tracking_file)
    counts = []
    for index, label in enumerate(labels):
        if label is not None:
            count = int(np.count_nonzero(_instance_image(sequence, index) == label))
            if count >= min_mask_px:
                counts.append((count, index, label))
    if not counts:
        what = "fruit id" if use_groundtruth_ids or tracking_file else "instance id"
        raise NotFoundError(
            f"{folder}: no frame has {min_mask_px}+ pixels of {what} {instance_id}",
            reason="INSTANCE_NOT_FOUND",
            metadata={"instance_id": instance_id},
        )
    chosen = sorted(sorted(counts, key=lambda c: (-c[0], c[1]))[:max_views], key=lambda c: c[1])
    K = sequence.camera.K
    views = []
    for _, index, label in chosen:
        frame = sequence[index]
        views.append(crop_view(K, frame.T_world_camera, frame.depth_m, frame.instances == label))
    return views
