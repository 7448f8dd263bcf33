"""Which admission rule keeps fruit ids best in fruitmap.mapper.tracking.projective_iou.

Usage (the run quoted in the tracking module: five rows per species, two with odometry drift):
    for s in 1 2 3 4 5; do
        .venv/bin/fruitmap synth --out /tmp/trk/seq$s --species sweet_pepper --fruits 10 \
            --frames 150 --seed $s
        .venv/bin/fruitmap synth --out /tmp/trk/straw$s --species strawberry --fruits 10 \
            --frames 150 --seed $s
    done
    .venv/bin/fruitmap synth --out /tmp/trk/seq1_drift --species sweet_pepper --fruits 10 \
        --frames 150 --seed 1 --pose-noise 0.01
    .venv/bin/fruitmap synth --out /tmp/trk/straw1_drift --species strawberry --fruits 10 \
        --frames 150 --seed 1 --pose-noise 0.01
    .venv/bin/python studies/mapper_tracking_rule.py /tmp/trk/seq{1,2,3,4,5} \
        /tmp/trk/straw{1,2,3,4,5} /tmp/trk/seq1_drift /tmp/trk/straw1_drift

A minimal stand-in of the mapper loop runs every rule on every row: per frame, the detections
(fruitmap.mapper.tracking.detections), targets = the surface points of the submaps seen in the
last 10 frames, associate(); each matched detection's masked depth crop (box + 8 px, K shifted)
is fused into its submap (TsdfVolume, 3 mm, no colour, 0.3-1.3 m); an unmatched detection of
>= 400 px starts a submap. Then, with the ground truth's label -> true fruit of every frame:
- split: extra submaps of a true fruit (each with >= 3 of its frames), summed over the fruits;
- merged: submaps holding >= 3 frames of each of two true fruits;
- false: submaps of >= 3 frames, most of them segmenter false positives;
- unmatched: detections of true fruits that matched no submap (a new submap or dropped);
- kept: of all detections of true fruits, the share that went to their fruit's main submap
  (the one with most of its frames; small unmatched detections count as not kept);
- associate() time per frame (median, 95th percentile) with how many targets and detections,
  and, apart from the rows, with 10 fruit-sized targets all in view and 6 detections.
Open3D is limited to 2 threads. Prints markdown.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fruitmap.geometry.sphere_points import facing_hemisphere

THREADS = 2
VOXEL_M = 0.003
ACTIVE_FRAMES = 10
NEW_SUBMAP_PIXELS = 400
# The design's 0.4-1.3 m would leave most strawberry submaps empty: the synthetic strawberry
# rows pass their fruits at 0.30-0.47 m (seeds 1-3: medians 0.34-0.45 m); the sensor starts at
# 0.3 m.
DEPTH_RANGE_M = (0.3, 1.3)
CROP_MARGIN = 8
MIN_FRAMES = 3

# name -> ProjectiveIouTracker keyword arguments.
RULES = {
    "IoU >= 0.15 (brief)": {"min_containment": None},
    "IoU >= 0.15 or inside >= 0.5 (default)": {},
    "IoU >= 0.15 or inside >= 0.7": {"min_containment": 0.7},
    "IoU >= 0.25": {"min_iou": 0.25, "min_containment": None},
    "default, depth within 4 voxels": {"depth_tolerance_voxels": 4.0},
}


@dataclass
class _Submap:
    submap_id: int
    species: str
    volume: object
    last_seen: int
    truths: list = field(default_factory=list)  # true fruit id (or None) of each fused frame
    surface: np.ndarray | None = None


def _fuse(submap: _Submap, detection, depth_m: np.ndarray, K: np.ndarray, T_world_camera):
    """Fuse the detection's masked depth crop into the submap; its surface is stale then."""
    height, width = depth_m.shape
    x0, y0, x1, y1 = detection.box
    x0, y0 = max(0, x0 - CROP_MARGIN), max(0, y0 - CROP_MARGIN)
    x1, y1 = min(width, x1 + CROP_MARGIN), min(height, y1 + CROP_MARGIN)
    crop = np.where(detection.mask[y0:y1, x0:x1], depth_m[y0:y1, x0:x1], 0.0)
    K_crop = K.copy()
    K_crop[0, 2] -= x0
    K_crop[1, 2] -= y0
    submap.volume.integrate(crop.astype(np.float32), K_crop, T_world_camera)
    submap.surface = None


def _run_row(frames, K, species_of_label, frame_labels, tracker_kwargs) -> dict:
    from fruitmap.mapper.map.tsdf_volume import TsdfVolume
    from fruitmap.mapper.tracking.detections import detections_in_frame
    from fruitmap.mapper.tracking.projective_iou import ProjectiveIouTracker, TrackTarget

    tracker = ProjectiveIouTracker(**tracker_kwargs)
    submaps: list[_Submap] = []
    times_ms, target_counts, detection_counts = [], [], []
    truth_detections: Counter = Counter()  # true fruit -> detections of it
    unmatched = 0  # detections of true fruits that matched no submap
    for index, (depth_m, instances, T_world_camera) in enumerate(frames):
        detections = detections_in_frame(instances, species_of_label)
        truth = frame_labels[index]
        active = [s for s in submaps if index - s.last_seen <= ACTIVE_FRAMES]
        for submap in active:
            if submap.surface is None:
                submap.surface = submap.volume.surface_points()
        targets = [
            TrackTarget(s.submap_id, s.species, s.surface, VOXEL_M)
            for s in active
            if len(s.surface)
        ]
        start = time.perf_counter()
        matches = tracker.associate(detections, targets, depth_m, K, T_world_camera)
        times_ms.append(1e3 * (time.perf_counter() - start))
        target_counts.append(len(targets))
        detection_counts.append(len(detections))

        by_id = {s.submap_id: s for s in submaps}
        matched = {m.label: by_id[m.submap_id] for m in matches}
        for detection in detections:
            true_id = truth.get(detection.label)
            if true_id is not None:
                truth_detections[true_id] += 1
            submap = matched.get(detection.label)
            if submap is None:
                if true_id is not None:
                    unmatched += 1
                if detection.pixels < NEW_SUBMAP_PIXELS:
                    continue
                volume = TsdfVolume(voxel_m=VOXEL_M, with_color=False, depth_range_m=DEPTH_RANGE_M)
                submap = _Submap(len(submaps), detection.species, volume, index)
                submaps.append(submap)
            _fuse(submap, detection, depth_m, K, T_world_camera)
            submap.truths.append(true_id)
            submap.last_seen = index
    return _score(submaps, truth_detections) | {
        "unmatched": unmatched,
        "ms": times_ms,
        "targets": target_counts,
        "detections": detection_counts,
    }


def _score(submaps: list[_Submap], truth_detections: Counter) -> dict:
    counts = [Counter(s.truths) for s in submaps]
    fruits = sorted(truth_detections)
    split = 0
    kept = 0
    for fruit in fruits:
        holding = [c[fruit] for c in counts if c[fruit] >= MIN_FRAMES]
        split += max(0, len(holding) - 1)
        kept += max((c[fruit] for c in counts), default=0)
    merged = sum(
        1 for c in counts if sum(1 for k, n in c.items() if k is not None and n >= MIN_FRAMES) >= 2
    )
    false = sum(1 for c in counts if c.total() >= MIN_FRAMES and 2 * c[None] > c.total())
    return {
        "fruits": sum(1 for f in fruits if truth_detections[f] >= MIN_FRAMES),
        "submaps": sum(1 for c in counts if c.total() >= MIN_FRAMES),
        "split": split,
        "merged": merged,
        "false": false,
        "kept": kept,
        "truth_detections": sum(truth_detections.values()),
    }


def _cost_in_view(K: np.ndarray, shape: tuple[int, int], repeats: int = 200) -> tuple:
    """associate() ms (median, p95) with 10 fruit-sized targets all in view, 6 detected."""
    from fruitmap.mapper.tracking.detections import detections_in_frame
    from fruitmap.mapper.tracking.projective_iou import (
        ProjectiveIouTracker,
        TrackTarget,
        render_target,
    )

    T_world_camera = np.eye(4)
    targets = []
    for k in range(10):
        # 4 cm spheres on a 5 x 2 grid 0.5-0.6 m away: they fill most of a 640x480 frame.
        centre = np.array([-0.2 + 0.1 * (k % 5), -0.07 + 0.14 * (k // 5), 0.5 + 0.01 * k])
        points = facing_hemisphere(centre, 0.04, np.zeros(3), VOXEL_M)
        targets.append(TrackTarget(k, "sweet_pepper", points, VOXEL_M))
    # The frame: the rendered targets themselves, nearer ones win; 6 of them detected.
    depth = np.full(shape, np.inf, np.float32)
    instances = np.zeros(shape, np.uint16)
    for target in targets:
        view = render_target(target, K, T_world_camera, shape)
        x0, y0, x1, y1 = view.box
        nearer = view.depth_m < depth[y0:y1, x0:x1]
        depth[y0:y1, x0:x1][nearer] = view.depth_m[nearer]
        if target.submap_id < 6:
            instances[y0:y1, x0:x1][nearer] = target.submap_id + 1
    depth[~np.isfinite(depth)] = 0.0
    detections = detections_in_frame(instances, {k: "sweet_pepper" for k in range(1, 7)})
    tracker = ProjectiveIouTracker()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        matches = tracker.associate(detections, targets, depth, K, T_world_camera)
        times.append(1e3 * (time.perf_counter() - start))
    assert len(matches) == 6
    return float(np.median(times)), float(np.percentile(times, 95))


def _load(folder: Path):
    from fruitmap.sequence import Sequence

    sequence = Sequence(folder)
    frames = []
    for index in range(len(sequence)):
        frame = sequence[index]
        frames.append((frame.depth_m, frame.instances, frame.T_world_camera))
    species = sorted(set(sequence.instance_classes.values()))
    return (
        frames,
        sequence.camera.K,
        sequence.instance_classes,
        sequence.groundtruth.frame_labels,
        "/".join(species),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequences", type=Path, nargs="+")
    args = parser.parse_args()

    import open3d as o3d

    o3d.utility.set_max_threads(THREADS)
    results: dict[str, list[tuple[str, dict]]] = {name: [] for name in RULES}
    shape, K = None, None
    for folder in args.sequences:
        frames, K, species_of_label, frame_labels, species = _load(folder)
        shape = frames[0][0].shape
        for name, kwargs in RULES.items():
            result = _run_row(frames, K, species_of_label, frame_labels, kwargs)
            results[name].append((f"{folder.name} ({species})", result))

    header = (
        "| row | true fruits | submaps | split | merged | false | unmatched | kept % "
        "| associate ms (median / p95) | targets / detections (median) |"
    )
    summary = []
    for name, rows in results.items():
        print(f"\n### {name}\n")
        print(header)
        print("|---|---|---|---|---|---|---|---|---|---|")
        for row, r in rows:
            print(
                f"| {row} | {r['fruits']} | {r['submaps']} | {r['split']} | {r['merged']} "
                f"| {r['false']} | {r['unmatched']} "
                f"| {100 * r['kept'] / r['truth_detections']:.1f} "
                f"| {np.median(r['ms']):.2f} / {np.percentile(r['ms'], 95):.2f} "
                f"| {np.median(r['targets']):.0f} / {np.median(r['detections']):.0f} |"
            )
        counted = ("fruits", "submaps", "split", "merged", "false", "unmatched", "kept")
        counted += ("truth_detections",)
        total = {k: sum(r[k] for _, r in rows) for k in counted}
        all_ms = np.concatenate([r["ms"] for _, r in rows])
        summary.append((name, total, all_ms))
    print("\n### All rows\n")
    print(
        "| rule | true fruits | their detections | submaps | split | merged | false | unmatched "
        "| kept % | associate ms (median / p95) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, t, all_ms in summary:
        print(
            f"| {name} | {t['fruits']} | {t['truth_detections']} | {t['submaps']} "
            f"| {t['split']} | {t['merged']} "
            f"| {t['false']} | {t['unmatched']} | {100 * t['kept'] / t['truth_detections']:.1f} "
            f"| {np.median(all_ms):.2f} / {np.percentile(all_ms, 95):.2f} |"
        )
    median_ms, p95_ms = _cost_in_view(K, shape)
    print(
        f"\nassociate() with 10 targets all in view and 6 detections ({shape[1]}x{shape[0]}, "
        f"default rule, 200 calls): median {median_ms:.2f} ms, p95 {p95_ms:.2f} ms"
    )


if __name__ == "__main__":
    main()
