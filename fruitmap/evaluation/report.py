"""Scores a result folder (`fruitmap run` layout) against a sequence's ground truth.

Predicted fruits are matched one-to-one to true fruits by centre distance (Hungarian, gated at
`match_distance_m`); each match is scored with the metrics of fruitmap.evaluation.metrics. The
report counts misses and false fruits too, so a run that finds half the fruits cannot look good.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fruitmap.evaluation import metrics

DEFAULT_MATCH_DISTANCE_M = 0.05
SUMMARY_KEYS = (
    "chamfer_mm",
    "fscore",
    "precision",
    "recall",
    "rotation_error_deg",
    "translation_error_mm",
    "volume_error",
)


def score_results(
    entries: list[dict],
    groundtruth,
    *,
    match_distance_m: float = DEFAULT_MATCH_DISTANCE_M,
    seed: int = 0,
) -> dict:
    """Per-fruit metrics and their summary for fruits.json `entries` (meshes resolved)."""
    import trimesh

    completed = [e for e in entries if e.get("mesh") and e.get("T_world_object") is not None]
    pred_centres = np.array([np.asarray(e["T_world_object"])[:3, 3] for e in completed])
    gt_centres = np.array([fruit.centre for fruit in groundtruth.fruits])
    pairs = metrics.match_fruits(pred_centres, gt_centres, match_distance_m)
    rng = np.random.default_rng(seed)
    fruits = []
    for pred_index, gt_index in pairs:
        entry, truth = completed[pred_index], groundtruth.fruits[gt_index]
        pred_mesh = trimesh.load(entry["mesh"], force="mesh", process=False)
        gt_mesh = truth.load_mesh()
        T_pred = np.asarray(entry["T_world_object"], dtype=np.float64)
        row = {"gt_id": truth.id, "pred_id": entry["id"], "status": entry.get("status")}
        # What the completion itself said about its support (absent in older result folders).
        for key in ("observed_fraction", "contradicted_fraction"):
            if entry.get(key) is not None:
                row[key] = float(entry[key])
        row.update(metrics.shape_metrics(pred_mesh, gt_mesh, rng=rng))
        row["rotation_error_deg"] = metrics.rotation_error_deg(T_pred, truth.T_world_object)
        row["translation_error_mm"] = metrics.translation_error_mm(T_pred, truth.T_world_object)
        row["volume_error"] = metrics.volume_error(pred_mesh, gt_mesh)
        fruits.append(row)
    summary = {
        "true_fruits": len(groundtruth.fruits),
        "predicted_fruits": len(entries),
        "completed_fruits": len(completed),
        "matched_fruits": len(pairs),
        "implausible_fruits": sum(e.get("status") == "implausible" for e in completed),
        "missed_fruits": len(groundtruth.fruits) - len(pairs),
        "false_fruits": len(completed) - len(pairs),
        "match_distance_m": match_distance_m,
    }
    for key in SUMMARY_KEYS:
        values = [row[key] for row in fruits]
        summary[f"median_{key}"] = float(np.median(values)) if values else None
        summary[f"mean_{key}"] = float(np.mean(values)) if values else None
    return {"summary": summary, "fruits": fruits}


def _markdown(report: dict, title: str) -> str:
    s = report["summary"]
    lines = [
        f"# {title}",
        "",
        f"{s['matched_fruits']} of {s['true_fruits']} true fruits matched "
        f"({s['missed_fruits']} missed, {s['false_fruits']} false, "
        f"match gate {1000 * s['match_distance_m']:.0f} mm); "
        f"completions reported implausible: {s.get('implausible_fruits', 0)} of "
        f"{s['completed_fruits']}.",
        "",
        "| metric | median | mean |",
        "| --- | --- | --- |",
    ]
    for key in SUMMARY_KEYS:
        median, mean = s[f"median_{key}"], s[f"mean_{key}"]
        if median is None:
            continue
        scale = 100.0 if key in ("fscore", "precision", "recall", "volume_error") else 1.0
        unit = " %" if scale == 100.0 else ""
        lines.append(f"| {key} | {scale * median:.2f}{unit} | {scale * mean:.2f}{unit} |")
    lines += [
        "",
        "| true id | pred id | status | chamfer mm | F-score % | E_rot deg | E_tran mm "
        "| observed % | contradicted % |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def percent(row, key):
        return f"{100 * row[key]:.0f}" if key in row else "-"

    for row in report["fruits"]:
        lines.append(
            f"| {row['gt_id']} | {row['pred_id']} | {row['status']} | {row['chamfer_mm']:.2f} | "
            f"{100 * row['fscore']:.1f} | {row['rotation_error_deg']:.1f} | "
            f"{row['translation_error_mm']:.1f} | {percent(row, 'observed_fraction')} | "
            f"{percent(row, 'contradicted_fraction')} |"
        )
    return "\n".join(lines) + "\n"


def write_plot(report: dict, path: Path) -> None:
    """errors.png: chamfer, rotation and translation error per matched fruit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["fruits"]
    figure, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for axis, key, label in zip(
        axes,
        ("chamfer_mm", "rotation_error_deg", "translation_error_mm"),
        ("chamfer (mm)", "rotation error (deg)", "translation error (mm)"),
        strict=True,
    ):
        positions = np.arange(len(rows))
        axis.bar(positions, [r[key] for r in rows], color="#4a7d3b")
        axis.set_xticks(positions, [str(r["gt_id"]) for r in rows])
        axis.set_title(label)
        axis.set_xlabel("true fruit id")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def write_report(report: dict, out_dir: str | Path, title: str = "fruitmap evaluation") -> Path:
    """Writes report.json, report.md and errors.png into `out_dir`; returns report.md."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(report, indent=2))
    (out / "report.md").write_text(_markdown(report, title))
    if report["fruits"]:
        write_plot(report, out / "errors.png")
    return out / "report.md"
