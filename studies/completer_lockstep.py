"""Fits from several starts one by one against in lock-step (services/completer/lockstep.py).

Usage: .venv/bin/python studies/completer_lockstep.py [--species sweet_pepper strawberry]
       [--sets s0,s1000] [--count 20] [--repeats 3] [--threads 1]

Supports decision 033 (docs/decisions/033-fits-in-lock-step.md). Each benchmark case
(wire-format input, default parameters) is completed with `pipeline.LOCKSTEP_FITS` False and
True in turn, `--repeats` times each, in one process, so that the host's drift hits both arms
alike. Prints one markdown row per species, set and arm: median and mean time per fruit (each
case's median over the repeats), the median of the per-case time ratios lock-step / one by
one, over all cases and over the cases with refits (restarts or pose spread: more than one
joint fit), the median decoder calls and points per completion, and the mean chamfer,
F-score@5mm and E_rot.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main() -> None:
    import torch

    import fruitmap.completer.pipeline as pipeline
    from fruitmap.evaluation.harness import score, wire_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", nargs="+", default=["sweet_pepper", "strawberry"])
    parser.add_argument("--sets", default="s0,s1000")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    arms = {"one by one": False, "lock-step": True}
    print(
        "| species | set | arm | median (mean) s / fruit | ratio, all (refitted) cases | "
        "decoder calls | decoder points | chamfer mm | F@5mm % | E_rot deg |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for species in args.species:
        prior = load_prior(species)
        for set_name in args.sets.split(","):
            if set_name == "hard":
                cases = wire_cases(species, args.count, case_set="hard")
            else:
                cases = wire_cases(species, args.count, int(set_name.removeprefix("s")))
            pipeline.complete(cases[0].inp, prior)  # untimed warm-up
            rows: dict[str, list] = {arm: [] for arm in arms}
            for case in cases:
                times: dict[str, list[float]] = {arm: [] for arm in arms}
                last = {}
                for _ in range(args.repeats):
                    for arm, lockstep in arms.items():
                        pipeline.LOCKSTEP_FITS = lockstep
                        started = time.perf_counter()
                        last[arm] = pipeline.complete(case.inp, prior)
                        times[arm].append(time.perf_counter() - started)
                for arm in arms:
                    result = last[arm]
                    refitted = result.pose_spread is not None or "rotations" in (
                        result.status_message
                    )
                    rows[arm].append(
                        (statistics.median(times[arm]), score(case, result), result, refitted)
                    )
            pipeline.LOCKSTEP_FITS = True
            base = [row[0] for row in rows["one by one"]]
            refitted = [row[3] for row in rows["one by one"]]
            for arm in arms:
                seconds = [row[0] for row in rows[arm]]
                ratios = [t / b for t, b in zip(seconds, base, strict=True)]
                refit_ratios = [r for r, f in zip(ratios, refitted, strict=True) if f]
                work = [row[2].decoder_work for row in rows[arm]]
                scores = [row[1] for row in rows[arm]]
                refit_text = (
                    f"{statistics.median(refit_ratios):.3f} ({len(refit_ratios)} cases)"
                    if refit_ratios
                    else "- (0 cases)"
                )
                print(
                    f"| {species} | {set_name} | {arm} | {statistics.median(seconds):.3f} "
                    f"({np.mean(seconds):.3f}) | {statistics.median(ratios):.3f}, {refit_text} | "
                    f"{statistics.median(w.forward_calls + w.jacobian_calls for w in work):.0f} | "
                    f"{statistics.median(w.forward_points + w.jacobian_points for w in work):.0f}"
                    f" | {np.mean([s.chamfer_mm for s in scores]):.2f} | "
                    f"{100 * np.mean([s.fscore for s in scores]):.1f} | "
                    f"{np.mean([s.rotation_error_deg for s in scores]):.1f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
