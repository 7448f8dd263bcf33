"""`fruitmap prior loo`: what a prior from a few scans knows about a scan it has not seen.

For each of the given scans in turn, a prior is trained on the others (with each requested
amount of augmentation, fruitmap.priors.augmentation) and then fitted to the held-out scan:

- **known pose** (fruitmap.priors.evaluate): the latent-only fit of `prior eval`, scored by
  chamfer, F-score at 5 mm and the equatorial diameter's error;
- **partial views** (optional, fruitmap.evaluation.size_benchmark): the held-out scan as a
  partially seen fruit (1 and 5 views, 30-90 % of its visible side unoccluded), completed by
  the full method; the diameter's error beside the naive estimates.

Every variant of a fold gets the same number of optimiser steps (`steps`), so augmentation is
compared at equal training cost: with few shapes an epoch is one step, with augmentation many.
The species definition of a fold is `definition` when given, else derived from the fold's own
training scans (fruitmap.species_derivation), so the held-out scan does not leak into it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.augmentation import AugmentationConfig
from fruitmap.priors.train import TrainingConfig
from fruitmap.species_definition import SpeciesDefinition


@dataclass
class LeaveOneOutConfig:
    steps: int = 1500  # optimiser steps per trained prior
    augment: Sequence[int] = (0, 12)  # new shapes per training scan, one prior each
    partial_cases: int = 0  # partial-view cases of the held-out scan per view count
    training: TrainingConfig = field(default_factory=TrainingConfig)
    architecture: dict | None = None
    device: str = "cpu"

    def check(self, scans: int) -> None:
        if scans < 3:
            raise InvalidArgumentError(
                f"leave-one-out needs at least 3 scans (2 to train on), got {scans}",
                reason="TOO_FEW_SCANS",
            )
        if self.steps < 1 or not self.augment or min(self.augment) < 0 or self.partial_cases < 0:
            raise InvalidArgumentError(
                "steps must be >= 1, augment a non-empty list of counts >= 0, partial cases >= 0",
                reason="BAD_ARG",
            )


def epochs_for(steps: int, shapes: int, shapes_per_batch: int) -> int:
    """Epochs that make at least `steps` optimiser steps over `shapes` shapes."""
    batches = -(-shapes // shapes_per_batch)
    return max(1, -(-steps // batches))


def leave_one_out(
    species: str,
    meshes: Sequence[trimesh.Trimesh],
    names: Sequence[str],
    config: LeaveOneOutConfig,
    *,
    definition: SpeciesDefinition | None = None,
    out_dir: str | Path | None = None,
    progress: Callable[[str], None] = print,
) -> dict:
    """Every fold's priors and scores; priors are written to `out_dir` when given."""
    from fruitmap.evaluation.size_benchmark import VIEW_COUNTS, rows_json, size_cases
    from fruitmap.priors.evaluate import FitProtocol
    from fruitmap.priors.train import train_prior
    from fruitmap.species_derivation import derive_definition

    config.check(len(meshes))
    folds = []
    for held, (held_mesh, held_name) in enumerate(zip(meshes, names, strict=True)):
        train_meshes = [m for i, m in enumerate(meshes) if i != held]
        train_names = [n for i, n in enumerate(names) if i != held]
        fold_definition = definition or derive_definition(species, train_meshes)
        fold = {"held_out": held_name, "trained_on": train_names, "variants": []}
        for augment in config.augment:
            shapes = len(train_meshes) * (1 + augment)
            training = replace(
                config.training,
                epochs=epochs_for(config.steps, shapes, config.training.shapes_per_batch),
            )
            started = time.perf_counter()
            prior = train_prior(
                species,
                train_meshes,
                source=f"leave-one-out: {', '.join(train_names)} (without {held_name})",
                config=training,
                architecture=config.architecture,
                device=config.device,
                progress=False,
                definition=fold_definition,
                augmentation=AugmentationConfig(per_shape=augment, seed=training.seed)
                if augment
                else None,
            )
            train_s = time.perf_counter() - started
            if out_dir is not None:
                stem = Path(held_name).stem
                prior.save(Path(out_dir) / f"{species}-without-{stem}-augment{augment}.pt")
            known = {
                name: _known_pose_fit(prior, held_mesh, held, FitProtocol(surface_only=only))
                for name, only in (("samples", False), ("surface", True))
            }
            variant = {
                "augment": augment,
                "shapes": shapes,
                "epochs": training.epochs,
                "final_l1_mm": prior.training["final_l1_mm"],
                "train_s": train_s,
                "known_pose": known,
            }
            if config.partial_cases:
                rows = []
                for views in VIEW_COUNTS:
                    rows += size_cases(
                        prior,
                        config.partial_cases,
                        views=views,
                        shapes=[(held_mesh, held_name)],
                        device=config.device,
                    )
                variant["partial_views"] = rows_json(rows)
            fold["variants"].append(variant)
            progress(
                f"without {held_name}, augment {augment} ({shapes} shapes, {training.epochs} "
                f"epochs, {train_s:.0f} s): chamfer {known['samples']['chamfer_mm']:.3f} mm, "
                f"F {100 * known['samples']['fscore']:.2f} %, diameter error "
                f"{known['samples']['diameter_error_mm']:.2f} mm"
            )
        folds.append(fold)
    return {
        "species": species,
        "scans": list(names),
        "steps": config.steps,
        "augment": list(config.augment),
        "folds": folds,
    }


_SCORES = ("chamfer_mm", "precision", "recall", "fscore", "diameter_error_mm")


def _known_pose_fit(prior, mesh, seed: int, protocol) -> dict:
    """`evaluate_mesh_fit`, or NaN scores with the reason when the fit has no surface (a prior
    trained too briefly can decode to nothing)."""
    from fruitmap.errors import FittingError
    from fruitmap.priors.evaluate import evaluate_mesh_fit

    try:
        return evaluate_mesh_fit(prior, mesh, seed, protocol)
    except FittingError as error:
        return {**dict.fromkeys(_SCORES, float("nan")), "failed": error.reason}


def summary_markdown(result: dict) -> str:
    """Per held-out scan and augmentation: the known-pose scores, then the means; and the
    partial-view diameter errors where they were run."""
    lines = [
        "| held out | augment (shapes) | chamfer (mm) | F-score@5mm | diameter error (mm) | "
        "surface-only chamfer / diameter error |",
        "|---|---|---|---|---|---|",
    ]
    means: dict[int, list] = {}
    for fold in result["folds"]:
        for variant in fold["variants"]:
            s, o = variant["known_pose"]["samples"], variant["known_pose"]["surface"]
            means.setdefault(variant["augment"], []).append((s, o))
            failed = "; ".join(
                f"{name} fit failed: {fit['failed']}"
                for name, fit in (("samples", s), ("surface", o))
                if "failed" in fit
            )
            lines.append(
                f"| {fold['held_out']} | {variant['augment']} ({variant['shapes']}) | "
                f"{s['chamfer_mm']:.3f} | {100 * s['fscore']:.2f} % | "
                f"{s['diameter_error_mm']:.2f} | {o['chamfer_mm']:.3f} / "
                f"{o['diameter_error_mm']:.2f} |" + (f" {failed}" if failed else "")
            )
    for augment, pairs in means.items():
        failures = sum("failed" in pair[0] for pair in pairs)
        if failures == len(pairs):
            lines.append(f"| **mean** | **{augment}** | every fit failed | | | |")
            continue
        mean = {
            key: float(np.nanmean([pair[0][key] for pair in pairs]))
            for key in ("chamfer_mm", "fscore", "diameter_error_mm")
        }
        surface = {
            key: float(np.nanmean([pair[1][key] for pair in pairs]))
            for key in ("chamfer_mm", "diameter_error_mm")
        }
        lines.append(
            f"| **mean** | **{augment}** | **{mean['chamfer_mm']:.3f}** | "
            f"**{100 * mean['fscore']:.2f} %** | **{mean['diameter_error_mm']:.2f}** | "
            f"{surface['chamfer_mm']:.3f} / {surface['diameter_error_mm']:.2f} |"
            + (f" over the {len(pairs) - failures} folds that fitted" if failures else "")
        )
    partial = _partial_rows(result)
    if partial:
        from fruitmap.evaluation.size_benchmark import markdown

        lines += ["", markdown(partial).rstrip("\n")]
    return "\n".join(lines) + "\n"


def _partial_rows(result: dict) -> list:
    from fruitmap.evaluation.size_benchmark import SizeCase

    rows = []
    for fold in result["folds"]:
        for variant in fold["variants"]:
            for row in variant.get("partial_views", []):
                case = SizeCase(**row)
                case.species = f"{result['species']} (augment {variant['augment']})"
                rows.append(case)
    return rows
