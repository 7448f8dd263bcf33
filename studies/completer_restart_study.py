"""When should the completer refit a fruit from several rotations? The study behind the default.

Usage: .venv/bin/python studies/completer_restart_study.py --species strawberry
       [--sets 0,1000,2000] [--count 20] [--rotations 5] [--thresholds 0.4,0.45,0.5,0.55,0.6]

Supports decision 012 (docs/decisions/012-restarts-of-mostly-unseen-fruits.md). For every
`fruitmap bench completer` case of the given sets (wire-format input): one fit with restarts
off, its observed fraction, and one fit from each of the `--rotations` starts (upright and
tilted by 30 degrees all around; `complete(..., start_T_world_object=...)`). Then, offline, each
threshold t is the policy "below an observed fraction of t, keep the lowest-cost plausible fit
among the first one and the rotation fits". Prints, per threshold and set, the mean E_rot, the
mean chamfer and the mean number of full fits per fruit.

The offline policy differs from the pipeline's restarts in two details: each rotation fit here
is a separate completion (so an implausible one is itself refitted from upright, and rays are
drawn anew with the same seed), while the pipeline re-solves its one problem from each start.
`studies/completer_ab.py --params-a '{"restart_below_coverage": 0.0}'` measures the pipeline.
"""

from __future__ import annotations

import argparse
import statistics


def main() -> None:
    import torch

    from fruitmap.completer.parameters import CompletionParams
    from fruitmap.completer.pipeline import complete, rotation_start_poses
    from fruitmap.completer.types import CompletionStatus
    from fruitmap.evaluation.harness import score, wire_cases, with_params
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", default="strawberry")
    parser.add_argument("--sets", default="0,1000,2000", help="first case numbers")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--rotations", type=int, default=5)
    parser.add_argument("--thresholds", default="0.4,0.45,0.5,0.55,0.6")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    prior = load_prior(args.species)
    no_restart = CompletionParams(restart_below_coverage=0.0)
    sets = [int(first) for first in args.sets.split(",")]
    thresholds = [float(t) for t in args.thresholds.split(",")]

    fits: dict[int, list] = {}  # set -> per case: (observed fraction, [fit records])
    for first in sets:
        fits[first] = []
        for case in wire_cases(args.species, args.count, first):
            inp = with_params(case.inp, no_restart)

            def record(result, case=case):
                s = score(case, result)
                return {
                    "cost": sum(result.term_costs.values()),
                    "plausible": result.status is not CompletionStatus.IMPLAUSIBLE,
                    "rotation": s.rotation_error_deg,
                    "chamfer": s.chamfer_mm,
                }

            first_fit = complete(inp, prior)
            records = [record(first_fit)] + [
                record(complete(inp, prior, start_T_world_object=start))
                for start in rotation_start_poses(inp, prior, args.rotations)
            ]
            fits[first].append((first_fit.observed_fraction, records))
            print(f"fitted {case.name}", flush=True)

    def kept(records: list[dict]) -> dict:
        plausible = [r for r in records if r["plausible"]] or records
        return min(plausible, key=lambda r: r["cost"])

    header = " | ".join(f"set {first}: E_rot / chamfer / fits" for first in sets)
    print(f"\n| restart below | {header} |")
    print("|---" * (len(sets) + 1) + "|")
    for threshold in [0.0, *thresholds]:
        cells = []
        for first in sets:
            chosen, counts = [], []
            for fraction, records in fits[first]:
                candidates = records if fraction < threshold else records[:1]
                chosen.append(kept(candidates))
                counts.append(len(candidates))
            cells.append(
                f"{statistics.mean(c['rotation'] for c in chosen):.1f}° / "
                f"{statistics.mean(c['chamfer'] for c in chosen):.2f} mm / "
                f"{statistics.mean(counts):.1f}"
            )
        label = "never" if threshold == 0.0 else f"{threshold:g}"
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
