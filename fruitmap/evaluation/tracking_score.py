"""How well a map's fruits correspond to the true fruits: splits, merges, false fruits, misses.

From a run's tracking.json (per map fruit, the (frame, label) detections it integrated) and the
ground truth's frame_labels.json (per frame, each label's true fruit or None for a false
positive), each map fruit is the true fruit most of its detections were (or a false fruit when
most were false positives). Counted over the true fruits the segmenter detected in at least
`min_frames` frames with depth (`mappable_detections`: at least MIN_DEPTH_PIXELS pixels of the
mask with a depth in the map's range; a strawberry nearer than the sensor's 0.3 m has none), the
others being too little seen to ask a map to find:
- split: a true fruit that is the majority of k >= 2 map fruits counts k - 1;
- merge: a map fruit with >= `merge_frames` detections of each of two or more true fruits;
- false fruit: a map fruit whose detections were mostly false positives;
- miss: a true fruit (of those counted) that is no map fruit's majority.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

DEFAULT_MIN_FRAMES = 5
DEFAULT_MERGE_FRAMES = 3
MIN_DEPTH_PIXELS = 50


def mappable_detections(
    sequence, depth_range_m: tuple[float, float]
) -> list[dict[int, int | None]]:
    """frame_labels with only the detections that have MIN_DEPTH_PIXELS depths in range."""
    low, high = depth_range_m
    kept = []
    for index, labels in enumerate(sequence.groundtruth.frame_labels):
        frame = sequence[index]
        valid = (frame.depth_m >= low) & (frame.depth_m <= high)
        counts = np.bincount(frame.instances[valid].ravel(), minlength=65536)
        kept.append(
            {label: truth for label, truth in labels.items() if counts[label] >= MIN_DEPTH_PIXELS}
        )
    return kept


def score_tracking(
    tracking: dict,
    frame_labels: list[dict[int, int | None]],
    *,
    mappable: list[dict[int, int | None]] | None = None,
    min_frames: int = DEFAULT_MIN_FRAMES,
    merge_frames: int = DEFAULT_MERGE_FRAMES,
) -> dict:
    """Counts and per-fruit rows; `tracking` is the parsed tracking.json of a run,
    `mappable` the detections with depth (mappable_detections; default: all of them)."""
    detected: Counter = Counter()
    for labels in mappable if mappable is not None else frame_labels:
        for truth in labels.values():
            if truth is not None:
                detected[truth] += 1
    counted = {truth for truth, frames in detected.items() if frames >= min_frames}

    majority_of: dict[int, int | None] = {}
    merges, rows = 0, []
    for fruit_id, pairs in sorted(tracking["fruits"].items(), key=lambda kv: int(kv[0])):
        truths: Counter = Counter()
        for frame, label in pairs:
            labels = frame_labels[frame] if 0 <= frame < len(frame_labels) else {}
            truths[labels.get(int(label))] += 1
        majority, _ = truths.most_common(1)[0] if truths else (None, 0)
        majority_of[int(fruit_id)] = majority
        many = [t for t, n in truths.items() if t is not None and n >= merge_frames]
        merged = len(many) >= 2
        merges += merged
        rows.append(
            {
                "fruit_id": int(fruit_id),
                "true_id": majority,
                "frames": sum(truths.values()),
                "false_positive_frames": truths.get(None, 0),
                "merged_true_ids": sorted(many) if merged else [],
            }
        )
    fruits_of_truth: Counter = Counter(t for t in majority_of.values() if t is not None)
    splits = sum(n - 1 for t, n in fruits_of_truth.items() if n > 1 and t in counted)
    false_fruits = sum(1 for t in majority_of.values() if t is None)
    misses = sorted(t for t in counted if fruits_of_truth[t] == 0)
    return {
        "true_fruits": len(counted),
        "map_fruits": len(majority_of),
        "splits": splits,
        "merges": merges,
        "false_fruits": false_fruits,
        "misses": len(misses),
        "missed_true_ids": misses,
        "discarded_candidates": tracking.get("discarded_candidates", 0),
        "min_frames": min_frames,
        "fruits": rows,
    }
