"""`fruitmap eval`: a synthetic row mapped and completed, scored against its ground truth.

Three runs with the same completer, side by side in the report:
- `run`: the mapper with the projective tracker (what a robot has);
- `perfect_tracking`: the mapper with the ground-truth tracker (the same masks, depth and
  TSDFs, no association error): the difference to `run` is what tracking costs;
- `oracle`: no map: each true fruit's back-projected mask pixels of every frame, gathered
  through the ground truth (fruitmap/evaluation/oracle_run.py): the difference to
  `perfect_tracking` is what the TSDF submaps cost or gain.
Writes DIR/<run>/ (each a `fruitmap run` result folder) and DIR/report.json, DIR/report.md,
DIR/errors.png.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fruitmap.errors import NotFoundError
from fruitmap.evaluation.report import SUMMARY_KEYS, score_results, write_plot
from fruitmap.evaluation.tracking_score import score_tracking
from fruitmap.run_results import read_run_results

RUN_DIR, PERFECT_DIR, ORACLE_DIR = "run", "perfect_tracking", "oracle"
TITLES = {
    RUN_DIR: "mapper",
    PERFECT_DIR: "mapper, perfect tracking",
    ORACLE_DIR: "oracle observations, no map",
}


def evaluate_row(
    dataset: str | Path,
    out_dir: str | Path,
    *,
    settings=None,
    completer=None,
    completion_workers: int = 1,
    perfect_tracking: bool = True,
    oracle: bool = True,
    progress: bool = False,
) -> dict:
    """Runs, scores and writes the report; returns it (report.json's content). `completer`
    serves every run (the caller closes it); None maps only."""
    from fruitmap.mapper.pipeline import TRACKING_FILE, run_sequence
    from fruitmap.sequence import Sequence

    groundtruth = Sequence(dataset).groundtruth
    if groundtruth is None or groundtruth.frame_labels is None:
        raise NotFoundError(
            f"{dataset}: evaluation needs the ground truth of a synthetic sequence "
            "(groundtruth/fruits.json and frame_labels.json)",
            reason="NO_GROUNDTRUTH",
        )
    from fruitmap.evaluation.tracking_score import mappable_detections
    from fruitmap.mapper.settings import MapSettings

    mappable = mappable_detections(Sequence(dataset), (settings or MapSettings()).depth_range_m)
    out = Path(out_dir)
    variants = [(RUN_DIR, False)] + ([(PERFECT_DIR, True)] if perfect_tracking else [])
    report: dict = {"dataset": str(dataset)}
    for name, perfect in variants:
        summary = run_sequence(
            dataset,
            out / name,
            settings=settings,
            completer=completer,
            completion_workers=completion_workers,
            perfect_tracking=perfect,
            progress=progress,
        )
        scores = score_results(read_run_results(out / name), groundtruth)
        tracking = json.loads((out / name / TRACKING_FILE).read_text())
        run_info = json.loads((out / name / "run.json").read_text())
        report[name] = {
            "completion": scores,
            "tracking": score_tracking(tracking, groundtruth.frame_labels, mappable=mappable),
            "ingest_fps": summary.ingest_fps,
            "wall_s": summary.wall_s,
            "statuses": summary.statuses,
            "median_completion_s": run_info["median_completion_s"],
        }
    if oracle and completer is not None:
        from fruitmap.evaluation.oracle_run import run_oracle

        info = run_oracle(dataset, out / ORACLE_DIR, completer)
        seconds = info["completion_s"]
        report[ORACLE_DIR] = {
            "completion": score_results(read_run_results(out / ORACLE_DIR), groundtruth),
            "tracking": None,
            "ingest_fps": None,
            "wall_s": info["wall_s"],
            "median_completion_s": float(np.median(seconds)) if seconds else None,
        }
    (out / "report.json").write_text(json.dumps(report, indent=2))
    (out / "report.md").write_text(_markdown(report))
    if report[RUN_DIR]["completion"]["fruits"]:
        write_plot(report[RUN_DIR]["completion"], out / "errors.png")
    return report


def _value(summary: dict, key: str) -> str:
    value = summary.get(f"median_{key}")
    if value is None:
        return "-"
    if key in ("fscore", "precision", "recall", "volume_error"):
        return f"{100 * value:.1f} %"
    return f"{value:.2f}"


def _row(label: str, values) -> str:
    return f"| {label} | " + " | ".join(str(v) for v in values) + " |"


def _markdown(report: dict) -> str:
    names = [n for n in (RUN_DIR, PERFECT_DIR, ORACLE_DIR) if n in report]
    header = [_row("", [TITLES[n] for n in names]), "|---" * (len(names) + 1) + "|"]
    lines = [f"# fruitmap eval: {report['dataset']}", "", "## Tracking", "", *header]
    for key in ("true_fruits", "map_fruits", "splits", "merges", "false_fruits", "misses"):
        lines.append(
            _row(key, [report[n]["tracking"][key] if report[n]["tracking"] else "-" for n in names])
        )
    lines += ["", "## Completed fruits (medians over the matched fruits)", "", *header]
    for key in ("matched_fruits", "implausible_fruits", "missed_fruits", "false_fruits"):
        lines.append(_row(key, [report[n]["completion"]["summary"][key] for n in names]))
    for key in SUMMARY_KEYS:
        lines.append(_row(key, [_value(report[n]["completion"]["summary"], key) for n in names]))
    seconds = [report[n]["median_completion_s"] for n in names]
    lines.append(_row("completion s", ["-" if s is None else f"{s:.2f}" for s in seconds]))
    fps = [report[n]["ingest_fps"] for n in names]
    lines.append(_row("ingest fps", ["-" if f is None else f"{f:.1f}" for f in fps]))
    lines += ["", "## Per fruit (mapper)", ""]
    lines += [
        "| map fruit | true fruit | frames | status | chamfer mm | F-score % | E_rot deg "
        "| E_tran mm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    completion = {row["pred_id"]: row for row in report[RUN_DIR]["completion"]["fruits"]}
    for row in report[RUN_DIR]["tracking"]["fruits"]:
        scored = completion.get(row["fruit_id"])
        cells = [row["fruit_id"], row["true_id"], row["frames"]]
        if scored is None:
            cells += ["not matched", "-", "-", "-", "-"]
        else:
            cells += [
                scored["status"],
                f"{scored['chamfer_mm']:.2f}",
                f"{100 * scored['fscore']:.1f}",
                f"{scored['rotation_error_deg']:.1f}",
                f"{scored['translation_error_mm']:.1f}",
            ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"
