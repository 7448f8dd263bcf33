"""Completer speed against accuracy: the default sampling against the paper's.

Usage: .venv/bin/python studies/completer_speed_tradeoff.py [--count 20] [--threads 2]
       [--first-case 0]

Supports decision 011 (docs/decisions/011-cpu-sampling-and-lm-stop.md). Runs the `fruitmap
bench completer` cases (wire-format input, as the benchmark completes them) with the default
parameters and with the paper's pixels and ray samples (and the earlier defaults' rotation
hypotheses and LM tolerance), all with our latent weight, and prints one markdown row per
(species, setting): median wall time per fruit, median LM iterations, mean (median) chamfer,
F-score@5mm, E_rot and E_tran.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

SETTINGS = {
    "default (100+100 px, N=20, 3 hypotheses, the species' LM settings)": {},
    "300+300 px, N=30 (the paper's sampling)": {
        "foreground_pixels": 300,
        "background_pixels": 300,
        "ray_samples": 30,
    },
    "300+300 px, N=30, 5 hypotheses, tol 1e-3 (the earlier defaults)": {
        "foreground_pixels": 300,
        "background_pixels": 300,
        "ray_samples": 30,
        "rotation_hypotheses": 5,
        "relative_decrease_tolerance": 1e-3,
    },
}


def main() -> None:
    import torch

    from fruitmap.completer.parameters import CompletionParams
    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import score, wire_cases, with_params
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--first-case", type=int, default=0, help="as in the benchmark")
    parser.add_argument("--species", nargs="+", default=["sweet_pepper", "strawberry"])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(
        "| species | setting | median s / fruit | iterations | chamfer mm | F@5mm % "
        "| E_rot deg | E_tran mm |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for species in args.species:
        prior = load_prior(species)
        cases = wire_cases(species, args.count, args.first_case)
        complete(cases[0].inp, prior)  # warm-up
        for name, overrides in SETTINGS.items():
            times, iterations, rows = [], [], []
            for case in cases:
                inp = with_params(case.inp, CompletionParams(**overrides))
                started = time.perf_counter()
                result = complete(inp, prior)
                times.append(time.perf_counter() - started)
                iterations.append(result.iterations)
                s = score(case, result)
                rows.append(
                    (s.chamfer_mm, 100 * s.fscore, s.rotation_error_deg, s.translation_error_mm)
                )
            a = np.array(rows)
            mean, med = a.mean(axis=0), np.median(a, axis=0)
            cells = " | ".join(f"{mean[i]:.2f} ({med[i]:.2f})" for i in range(4))
            print(
                f"| {species} | {name} | {statistics.median(times):.3f} | "
                f"{statistics.median(iterations):.0f} | {cells} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
