"""Completer accuracy against the latent regulariser weight w_r, on the benchmark's partial fruits.

Usage: .venv/bin/python scripts/completer_latent_weight_study.py [--count 6] [--weights W ...]

Prints one markdown row per (species, w_r): median and mean chamfer (mm), F-score@5mm, +z rotation
error (deg), translation error (mm), CPU seconds per fruit (one torch thread), LM iterations.
The cases are fruitmap.evaluation.partial_fruit_cases (the `fruitmap bench completer` cases).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    import torch

    from fruitmap.completer.pipeline import complete
    from fruitmap.completer.types import CompletionParams
    from fruitmap.evaluation import metrics
    from fruitmap.evaluation.partial_fruit_cases import partial_fruit_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=6)
    parser.add_argument("--species", nargs="+", default=["sweet_pepper", "strawberry"])
    parser.add_argument("--weights", nargs="+", type=float, default=[5e-4, 2e-4, 1e-4])
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(
        "| species | w_r | chamfer mm (median / mean) | F@5mm | E_rot deg | E_tran mm "
        "| CPU s | it |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for species in args.species:
        prior = load_prior(species)
        cases = partial_fruit_cases(species, args.count)
        for weight in args.weights:
            rows = []
            for case in cases:
                case.inp.params = CompletionParams(latent_weight=weight)
                started = time.process_time()
                result = complete(case.inp, prior)
                cpu_s = time.process_time() - started
                shape = metrics.shape_metrics(
                    (result.vertices_world, result.faces), case.mesh_world
                )
                rows.append(
                    (
                        shape["chamfer_mm"],
                        shape["fscore"],
                        metrics.rotation_error_deg(result.T_world_object, case.T_world_object),
                        metrics.translation_error_mm(result.T_world_object, case.T_world_object),
                        cpu_s,
                        result.iterations,
                    )
                )
            a = np.array(rows)
            med, mean = np.median(a, axis=0), a.mean(axis=0)
            print(
                f"| {species} | {weight:g} | {med[0]:.2f} / {mean[0]:.2f} | "
                f"{med[1]:.3f} / {mean[1]:.3f} | {med[2]:.1f} / {mean[2]:.1f} | "
                f"{med[3]:.1f} / {mean[3]:.1f} | {med[4]:.2f} | {med[5]:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
