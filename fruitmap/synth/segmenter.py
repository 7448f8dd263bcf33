"""A model of a trained instance segmenter (a Mask R-CNN, say) applied to one frame.

From the true fruit ids of the visible pixels it makes what such a network outputs:
  - per-frame instance labels 1..K in an order that says nothing about fruit identity (the mapper
    must track fruits across frames; the true id per label goes to the ground truth only);
  - masks whose boundaries are eroded or dilated by up to two pixels (dilation spills onto the
    leaf or fruit behind, as real masks do);
  - missed detections, likelier for small or mostly hidden fruits, and never a detection of a
    fragment below `min_pixels`;
  - rare false-positive blobs on leaves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.synth.scene import Kind


@dataclass(frozen=True)
class SegmenterModel:
    min_pixels: int = 60
    miss_probability: float = 0.04
    # Extra miss probability 0.3 exp(-area / small_area_px) for small visible areas.
    small_area_px: float = 400.0
    # Boundary change in pixels (negative = eroded) and the probability of each.
    boundary_px: tuple[int, ...] = (-2, -1, 0, 1, 2)
    boundary_weights: tuple[float, ...] = (0.1, 0.25, 0.3, 0.25, 0.1)
    false_positives_per_frame: float = 0.08
    false_positive_area_px: tuple[float, float] = (150.0, 1500.0)


DEFAULT_SEGMENTER = SegmenterModel()


def _changed_boundary(mask: np.ndarray, pixels: int) -> np.ndarray:
    import cv2

    if pixels == 0:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    operation = cv2.dilate if pixels > 0 else cv2.erode
    return operation(mask.astype(np.uint8), kernel, iterations=abs(pixels)).astype(bool)


def _false_positive(kinds: np.ndarray, rng: np.random.Generator, model: SegmenterModel):
    """A fruit-sized elliptic blob centred on a leaf pixel, or None if no leaf is in view."""
    import cv2

    rows, cols = np.nonzero(kinds == int(Kind.LEAF))
    if len(rows) == 0:
        return None
    pick = rng.integers(len(rows))
    area = rng.uniform(*model.false_positive_area_px)
    ratio = rng.uniform(0.5, 1.0)
    a = np.sqrt(area / (np.pi * ratio))
    blob = np.zeros(kinds.shape, dtype=np.uint8)
    cv2.ellipse(
        blob, (int(cols[pick]), int(rows[pick])), (max(2, int(a)), max(2, int(a * ratio))),
        float(rng.uniform(0, 180)), 0, 360, 1, thickness=-1,
    )  # fmt: skip
    return blob.astype(bool)


def segment(
    fruit_ids: np.ndarray,
    kinds: np.ndarray,
    depth_m: np.ndarray,
    rng: np.random.Generator,
    model: SegmenterModel = DEFAULT_SEGMENTER,
) -> tuple[np.ndarray, dict[int, int | None]]:
    """(labels (H,W) uint16, {label: true fruit id or None for a false positive})."""
    ids, counts = np.unique(fruit_ids[fruit_ids > 0], return_counts=True)
    detections: list[tuple[float, np.ndarray, int | None]] = []
    pad = max(abs(p) for p in model.boundary_px) + 1
    h, w = fruit_ids.shape
    for fruit_id, count in zip(ids, counts, strict=True):
        p_miss = model.miss_probability + 0.3 * np.exp(-count / model.small_area_px)
        boundary = int(rng.choice(model.boundary_px, p=model.boundary_weights))
        if count < model.min_pixels or rng.uniform() < p_miss:
            continue
        mask = fruit_ids == fruit_id
        rows, cols = np.nonzero(mask)
        r0, r1 = max(rows.min() - pad, 0), min(rows.max() + pad + 1, h)
        c0, c1 = max(cols.min() - pad, 0), min(cols.max() + pad + 1, w)
        crop = _changed_boundary(mask[r0:r1, c0:c1], boundary)
        if not crop.any():
            continue
        full = np.zeros_like(mask)
        full[r0:r1, c0:c1] = crop
        detections.append((float(np.median(depth_m[mask])), full, int(fruit_id)))
    for _ in range(rng.poisson(model.false_positives_per_frame)):
        blob = _false_positive(kinds, rng, model)
        if blob is not None:
            detections.append((float("inf"), blob, None))
    labels = np.zeros(fruit_ids.shape, dtype=np.uint16)
    label_to_fruit: dict[int, int | None] = {}
    order = rng.permutation(len(detections)) + 1
    # Far ones first, so the nearer mask wins where dilated masks meet; false positives never
    # cover a detected fruit.
    ranked = sorted(range(len(detections)), key=lambda i: -detections[i][0])
    for i in ranked:
        _, mask, fruit_id = detections[i]
        label = int(order[i])
        paint = mask if fruit_id is not None else mask & (labels == 0)
        labels[paint] = label
        label_to_fruit[label] = fruit_id
    # A label wholly covered by nearer masks did not survive: drop it from the map.
    present = set(np.unique(labels).tolist())
    return labels, {k: v for k, v in sorted(label_to_fruit.items()) if k in present}
