"""What each addition to the paper's association buys: tracking counts with and without it.

Usage: .venv/bin/python studies/mapper_tracking_stages.py SEQ [SEQ ...]

Maps each sequence folder (synthetic, with ground truth) with no completer under each variant
of MapSettings below and scores tracking as `fruitmap eval` does
(fruitmap.evaluation.tracking_score). Prints the totals over the sequences per variant.
Supports docs/decisions/002-tracking-association.md.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

VARIANTS = {
    "default": {},
    "no 3D second stage": {"proximity_fraction": 0.0},
    "every mask pixel into the submap": {"fruit_depth_band": 0.0},
    "both off": {"proximity_fraction": 0.0, "fruit_depth_band": 0.0},
}
COUNTS = ("true_fruits", "map_fruits", "splits", "merges", "false_fruits", "misses")


def main() -> None:
    from fruitmap.evaluation.tracking_score import mappable_detections, score_tracking
    from fruitmap.mapper.pipeline import TRACKING_FILE, run_sequence
    from fruitmap.mapper.settings import MapSettings
    from fruitmap.sequence import Sequence

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args()
    totals = {name: dict.fromkeys(COUNTS, 0) for name in VARIANTS}
    per_row = []
    for folder in args.sequences:
        sequence = Sequence(folder)
        labels = sequence.groundtruth.frame_labels
        for name, values in VARIANTS.items():
            settings = MapSettings(**values)
            mappable = mappable_detections(sequence, settings.depth_range_m)
            with tempfile.TemporaryDirectory() as out:
                run_sequence(folder, out, settings=settings)
                tracking = json.loads((Path(out) / TRACKING_FILE).read_text())
            score = score_tracking(tracking, labels, mappable=mappable)
            for key in COUNTS:
                totals[name][key] += score[key]
            per_row.append((folder, name, score))
        print(f"{folder} done", flush=True)
    print("\n| sequence | variant | " + " | ".join(COUNTS) + " |")
    print("|---|---|" + "---|" * len(COUNTS))
    for folder, name, score in per_row:
        print(f"| {folder} | {name} | " + " | ".join(str(score[k]) for k in COUNTS) + " |")
    print("\n| variant | " + " | ".join(COUNTS) + " |")
    print("|---|" + "---|" * len(COUNTS))
    for name, total in totals.items():
        print(f"| {name} | " + " | ".join(str(total[k]) for k in COUNTS) + " |")


if __name__ == "__main__":
    main()
