"""The mapper end to end on synthetic rows: tracking counts and completed fruits, per species.

For each species, rows of `seeds` (exact poses) and one more of `drift_seed` with odometry drift
(`pose_noise` m/m, 1 cm per metre by default) are synthesised and each is evaluated by
fruitmap.evaluation.row_evaluation (mapper, perfect tracking, oracle observations), plus the
same mapper with fruit submaps at the background's 1 cm ("a single 1 cm map": the paper's
multi-resolution claim, Sec. IV-C). Completed fruits are pooled over the rows of a species.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fruitmap.evaluation.row_evaluation import ORACLE_DIR, PERFECT_DIR, RUN_DIR

FIXED_RESOLUTION = "fixed_1cm"
VARIANTS = (RUN_DIR, PERFECT_DIR, ORACLE_DIR, FIXED_RESOLUTION)
TITLES = {
    RUN_DIR: "mapper (3 mm fruits, 1 cm background)",
    PERFECT_DIR: "mapper, perfect tracking",
    ORACLE_DIR: "oracle observations, no map",
    FIXED_RESOLUTION: "mapper, single 1 cm map",
}
METRICS = ("chamfer_mm", "fscore", "rotation_error_deg", "translation_error_mm")


@dataclass
class RowSpec:
    species: str
    seed: int
    pose_noise: float = 0.0

    @property
    def name(self) -> str:
        drift = f"-drift{self.pose_noise:g}" if self.pose_noise else ""
        return f"{self.species}-seed{self.seed}{drift}"


@dataclass
class RowsResult:
    rows: list[dict] = field(default_factory=list)  # per row: spec, tracking, per-variant fruits

    def pooled(self, species: str, variant: str) -> dict:
        """Mean and median of each metric over the matched fruits of a species' rows."""
        fruits = [
            f for row in self.rows if row["species"] == species for f in row["fruits"][variant]
        ]
        out = {"fruits": len(fruits)}
        for key in METRICS:
            values = [f[key] for f in fruits]
            out[f"mean_{key}"] = float(np.mean(values)) if values else None
            out[f"median_{key}"] = float(np.median(values)) if values else None
        return out


class RowsBenchmark:
    def __init__(
        self,
        out_dir: str | Path,
        specs: list[RowSpec],
        completer,
        *,
        frames: int = 300,
        fruits: int = 12,
        resume: bool = False,
    ):
        self.out = Path(out_dir)
        self.specs = specs
        self.completer = completer
        self.frames = frames
        self.fruits = fruits
        self.resume = resume

    def run(self, progress=print) -> RowsResult:
        from fruitmap.evaluation.row_evaluation import evaluate_row
        from fruitmap.mapper.settings import MapSettings

        result = RowsResult()
        for spec in self.specs:
            folder = self.out / spec.name
            sequence = self._synth(spec, folder / "sequence")
            report = self._evaluated(folder / "eval") or evaluate_row(
                sequence, folder / "eval", completer=self.completer
            )
            fixed = self._evaluated(folder / "eval_fixed_1cm") or evaluate_row(
                sequence,
                folder / "eval_fixed_1cm",
                settings=MapSettings(fruit_voxel_m=0.01),
                completer=self.completer,
                perfect_tracking=False,
                oracle=False,
            )
            report[FIXED_RESOLUTION] = fixed[RUN_DIR]
            result.rows.append(
                {
                    "row": spec.name,
                    "species": spec.species,
                    "seed": spec.seed,
                    "pose_noise": spec.pose_noise,
                    "tracking": {
                        v: report[v]["tracking"] for v in VARIANTS if report[v]["tracking"]
                    },
                    "fruits": {v: report[v]["completion"]["fruits"] for v in VARIANTS},
                    "summaries": {v: report[v]["completion"]["summary"] for v in VARIANTS},
                    "ingest_fps": report[RUN_DIR]["ingest_fps"],
                }
            )
            progress(f"{spec.name}: done")
        return result

    def _evaluated(self, folder: Path) -> dict | None:
        """The report of an evaluation already done in OUT (with `resume`), else None."""
        import json

        path = folder / "report.json"
        return json.loads(path.read_text()) if self.resume and path.is_file() else None

    def _synth(self, spec: RowSpec, folder: Path) -> Path:
        from fruitmap.synth.pipeline import generate_row

        if not (folder / "poses.txt").is_file():
            generate_row(
                folder,
                species=spec.species,
                fruits=self.fruits,
                frames=self.frames,
                seed=spec.seed,
                pose_noise_m_per_m=spec.pose_noise,
            )
        return folder


def markdown(result: RowsResult) -> str:
    """The tracking table (one line per row) and the pooled completion table per species."""
    lines = [
        "| row | true fruits | map fruits | splits | merges | false | misses | "
        "perfect tracking: map fruits | 1 cm map: map fruits | ingest fps |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in result.rows:
        t = row["tracking"][RUN_DIR]
        lines.append(
            f"| {row['row']} | {t['true_fruits']} | {t['map_fruits']} | {t['splits']} | "
            f"{t['merges']} | {t['false_fruits']} | {t['misses']} | "
            f"{row['tracking'][PERFECT_DIR]['map_fruits']} | "
            f"{row['tracking'][FIXED_RESOLUTION]['map_fruits']} | {row['ingest_fps']:.1f} |"
        )
    lines += [
        "",
        "| species | variant | fruits | chamfer mm mean / median | F-score@5mm % mean / median "
        "| E_rot deg mean / median | E_tran mm mean / median |",
        "|---|---|---|---|---|---|---|",
    ]
    for species in sorted({row["species"] for row in result.rows}):
        for variant in VARIANTS:
            p = result.pooled(species, variant)
            if not p["fruits"]:
                continue
            cells = []
            for key in METRICS:
                scale = 100.0 if key == "fscore" else 1.0
                cells.append(f"{scale * p[f'mean_{key}']:.2f} / {scale * p[f'median_{key}']:.2f}")
            lines.append(
                f"| {species} | {TITLES[variant]} | {p['fruits']} | " + " | ".join(cells) + " |"
            )
    return "\n".join(lines) + "\n"
