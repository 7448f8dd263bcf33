"""Refits that stop in the first fit's basin against refits run to their own stop.

Usage: .venv/bin/python studies/completer_refit_join.py --species sweet_pepper
       [--sets s0,s1000,s2000,hard] [--count 20] [--repeats 2] [--threads 1]

Supports decision 036 (docs/decisions/036-refits-stop-in-the-first-fits-basin.md). Completes
the cases of `fruitmap bench completer` (wire-format input, as the benchmark completes them)
with `refit_join.JOIN_REFITS` off (A) and on (B), alternating per case and repeat in one
process so that the host's drift hits both arms alike, and prints one markdown row per (set,
arm): cases refitted (restarts or pose-spread refits), the median time per fruit over all cases
and over the refitted ones, the median of the refitted cases' time ratios B / A, median decoder
points of the refitted cases, mean chamfer, F-score@5mm, E_rot and E_tran, results whose kept
pose moved (more than 0.1 deg or 0.1 mm from arm A's), axis-undetermined results, results more
than 45 deg off that are neither flagged undetermined nor implausible, results whose
`axis_determined` differs from arm A's, diameter ranges that hold the true diameter and their
median width.
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

SETS = {"s0": (0, "standard"), "s1000": (1000, "standard"), "s2000": (2000, "standard")}
SETS["hard"] = (0, "hard")


def main() -> None:
    import torch

    from fruitmap.completer import refit_join
    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import score, wire_cases
    from fruitmap.evaluation.metrics import rotation_error_deg, translation_error_mm
    from fruitmap.geometry.fruit_size import equatorial_diameter
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", required=True)
    parser.add_argument("--sets", default=",".join(SETS))
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    prior = load_prior(args.species)

    def run(case, join: bool):
        refit_join.JOIN_REFITS = join
        return complete(case.inp, prior)

    print(
        "| species | set | arm | refitted | median s (all) | median s (refitted) | B / A refitted "
        "| decoder points refitted | chamfer mm | F@5mm % | E_rot deg | E_tran mm | pose moved "
        "| axis undetermined | > 45 deg unflagged | flag unlike A | truth in diameter range "
        "| range width mm |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for set_name in [s for s in args.sets.split(",") if s]:
        first, case_set = SETS[set_name]
        cases = wire_cases(args.species, args.count, first, case_set=case_set)
        run(cases[0], False), run(cases[0], True)  # untimed warm-up
        arms = {"A": [], "B": []}
        for case in cases:
            times = {"A": [], "B": []}
            last = {}
            for _ in range(args.repeats):
                for arm, join in (("A", False), ("B", True)):
                    last[arm] = run(case, join)
                    times[arm].append(last[arm].timings["total_s"])
            true_diameter = equatorial_diameter(
                np.asarray(case.mesh_world.vertices), case.T_world_object
            )
            for arm, result in last.items():
                arms[arm].append((case, result, statistics.median(times[arm]), true_diameter))
        refitted = [i for i, row in enumerate(arms["A"]) if row[1].pose_spread is not None]
        for arm, rows in arms.items():
            s = [score(case, result) for case, result, _, _ in rows]
            seconds = [t for _, _, t, _ in rows]
            moved = sum(
                rotation_error_deg(r.T_world_object, a.T_world_object) > 0.1
                or translation_error_mm(r.T_world_object, a.T_world_object) > 0.1
                for (_, r, _, _), (_, a, _, _) in zip(rows, arms["A"], strict=True)
            )
            undetermined = sum(x.axis_determined is False for x in s)
            unflagged = sum(
                x.rotation_error_deg > 45.0
                and x.axis_determined is not False
                and x.status != "implausible"
                for x in s
            )
            ranges = [
                (r.size.diameter_range, d)
                for _, r, _, d in rows
                if r.size is not None and r.size.diameter_range is not None
            ]
            held = sum(g.min_m <= d <= g.max_m for g, d in ranges)
            width = statistics.median([1000 * (g.max_m - g.min_m) for g, _ in ranges] or [0.0])
            flags_unlike = sum(
                (r.pose_spread is None) != (a.pose_spread is None)
                or (
                    r.pose_spread is not None
                    and r.pose_spread.axis_determined != a.pose_spread.axis_determined
                )
                for (_, r, _, _), (_, a, _, _) in zip(rows, arms["A"], strict=True)
            )
            ratio = statistics.median(
                [rows[i][2] / arms["A"][i][2] for i in refitted] or [float("nan")]
            )
            work = [rows[i][1].decoder_work for i in refitted]
            points = statistics.median([w.forward_points + w.jacobian_points for w in work] or [0])
            accuracy = [
                np.mean([x.chamfer_mm for x in s]),
                100 * np.mean([x.fscore for x in s]),
                np.mean([x.rotation_error_deg for x in s]),
                np.mean([x.translation_error_mm for x in s]),
            ]
            print(
                f"| {args.species} | {set_name} | {arm} | {len(refitted)} "
                f"| {statistics.median(seconds):.3f} "
                f"| {statistics.median([seconds[i] for i in refitted] or [float('nan')]):.3f} "
                f"| {ratio:.3f} | {points / 1000:.0f}k | "
                + " | ".join(f"{v:.2f}" for v in accuracy)
                + f" | {moved} | {undetermined} | {unflagged} | {flags_unlike} "
                f"| {held} of {len(ranges)} | {width:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
