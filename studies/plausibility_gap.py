"""Which wrong fits do the completer's plausibility checks catch, and do the restarts help?

Usage: .venv/bin/python studies/plausibility_gap.py [--sets 0,1000,2000] [--count 20]
       [--seeds 0,1,2] [--threads 1]

For every `fruitmap bench completer` case of the given sets (wire-format input) and every fit
seed (which pixels are sampled: another seed is another plausible run, as another machine's
rounding would give), one completion with the restarts off and one with the species' restart
rule (strawberry: below an observed fraction of 0.4; sweet pepper: never, so it is also run
with 0.4). A fit is wrong when its +z axis is more than 45 degrees off or its chamfer is above
3 mm. For each variant it prints how many fits were wrong, how many of those each check flagged
(the pose bounds: scale and tilt; the views: contradicted excess), how many passed unflagged
with which observed fractions, and how many good fits were flagged.
Supports docs/decisions/001-portable-tests.md.
"""

from __future__ import annotations

import argparse

import numpy as np

WRONG_AXIS_DEG = 45.0
WRONG_CHAMFER_MM = 3.0
VARIANTS = {
    "strawberry": {"restarts off": 0.0, "restarts below 0.4 (default)": None},
    "sweet_pepper": {"restarts off (default)": None, "restarts below 0.4": 0.4},
}


def _record(result, case, prior, excess_bound: float) -> dict:
    from fruitmap.completer import plausibility
    from fruitmap.completer.initialisation import mean_shape_extent
    from fruitmap.evaluation.harness import score
    from fruitmap.species import species_info

    bounds = plausibility.bounds_for(
        species_info(case.species).height_range_m, mean_shape_extent(prior).height_m
    )
    scored = score(case, result)
    axis, chamfer = scored.rotation_error_deg, scored.chamfer_mm
    return {
        "case": case.name,
        "visibility": case.visibility,
        "observed": result.observed_fraction,
        "axis_deg": axis,
        "chamfer_mm": chamfer,
        "wrong": axis > WRONG_AXIS_DEG or chamfer > WRONG_CHAMFER_MM,
        "pose_flag": bool(plausibility.check(result.T_world_object, bounds)),
        "views_flag": result.contradicted_fraction - result.points_contradicted_fraction
        > excess_bound,
        "restarted": "rotations, kept" in result.status_message,
    }


def _summary(records: list[dict]) -> str:
    wrong = [r for r in records if r["wrong"]]
    good = [r for r in records if not r["wrong"]]
    pose = sum(r["pose_flag"] for r in wrong)
    views = sum(r["views_flag"] and not r["pose_flag"] for r in wrong)
    missed = [r for r in wrong if not (r["pose_flag"] or r["views_flag"])]
    false_alarms = sum(r["pose_flag"] or r["views_flag"] for r in good)
    observed = (
        f"{min(r['observed'] for r in missed):.2f}-{max(r['observed'] for r in missed):.2f}"
        if missed
        else "-"
    )
    axis_off = sum(r["axis_deg"] > WRONG_AXIS_DEG for r in wrong)
    return (
        f"{len(records)} | {len(wrong)} ({axis_off} axis) | {pose} | {views} | {len(missed)} | "
        f"{observed} | {false_alarms} | {np.mean([r['axis_deg'] for r in records]):.1f} | "
        f"{np.mean([r['chamfer_mm'] for r in records]):.2f}"
    )


def main() -> None:
    import torch

    from fruitmap.completer.parameters import CompletionParams
    from fruitmap.completer.pipeline import complete, resolved_params
    from fruitmap.evaluation.harness import wire_cases, with_params
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", default="0,1000,2000")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--species", default="strawberry,sweet_pepper")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    seeds = [int(s) for s in args.seeds.split(",")]

    lines = []
    missed_rows = []
    for species in args.species.split(","):
        prior = load_prior(species)
        records: dict[str, list[dict]] = {name: [] for name in VARIANTS[species]}
        for first in (int(s) for s in args.sets.split(",")):
            for case in wire_cases(species, args.count, first):
                for seed in seeds:
                    for name, threshold in VARIANTS[species].items():
                        params = CompletionParams(seed=seed)
                        if threshold is not None:
                            params = params.updated(restart_below_coverage=threshold)
                        result = complete(with_params(case.inp, params), prior)
                        excess_bound = resolved_params(species, params).max_contradicted_excess
                        row = _record(result, case, prior, excess_bound)
                        records[name].append(row | {"seed": seed})
                print(f"{species} {case.name} done", flush=True)
        for name, rows in records.items():
            lines.append(f"| {species} | {name} | {_summary(rows)} |")
            for row in rows:
                if row["wrong"] and not (row["pose_flag"] or row["views_flag"]):
                    missed_rows.append((species, name, row))

    print(
        "\n| species | variant | fits | wrong (axis > 45 deg) | caught by pose bounds | "
        "caught by the views only | wrong, unflagged | their observed fraction | "
        "good fits flagged | mean E_rot deg | mean chamfer mm |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(lines))
    print("\nWrong fits that no check flagged:")
    print("| species | variant | case | seed | visible | observed | axis deg | chamfer mm |")
    print("|---|---|---|---|---|---|---|---|")
    for species, name, r in missed_rows:
        print(
            f"| {species} | {name} | {r['case']} | {r['seed']} | {r['visibility']:.2f} | "
            f"{r['observed']:.2f} | {r['axis_deg']:.0f} | {r['chamfer_mm']:.2f} |"
        )


if __name__ == "__main__":
    main()
