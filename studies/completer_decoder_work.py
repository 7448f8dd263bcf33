"""Settings against accuracy and decoder work on every set: ray samples, pixels, points.

Usage: .venv/bin/python studies/completer_decoder_work.py --species sweet_pepper
       [--settings 'default;seed1;...'] [--sets s0,hard] [--count 20] [--threads 1]
       [--fruit-meshes DIR [--mesh-scale S]]   # adds the set 'scans': 21 cases of those meshes

Supports decisions 030 (docs/decisions/030-sixteen-ray-samples.md), 031
(docs/decisions/031-hypotheses-ranked-by-the-full-loss-not-adopted.md, run at commit 7546840,
which had that option) and 034 (`jacobian T`: the renderer's Jacobian tolerance,
rendering.JACOBIAN_TOLERANCE). Completes the cases
of `fruitmap bench completer` (wire-format input, as the benchmark completes them) on the three
standard sets (first case 0, 1000, 2000) and the hard set, with each setting's overrides on top
of the species' defaults, and prints one markdown row per (setting, set): median decoder points
per completion (forward-only + with Jacobians, `CompletionResult.decoder_work`), over all cases
and over those fitted once (no restarts or pose-spread refits, decision 027), median seconds,
mean chamfer, F-score@5mm, E_rot and E_tran. `seed1` redraws the pixels and points of the
default setting: how much the accuracy columns move from the draws alone. With --fruit-meshes
(a folder `fruitmap scans import` wrote) the set `scans` is the scanned-fruit set of
docs/benchmarks.md: 21 cases, case i on mesh i mod N.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

SETTINGS = {
    "default": {},
    "seed1": {"seed": 1},
    "surface 1000": {"surface_points": 1000},
    "pixels 70+70": {"foreground_pixels": 70, "background_pixels": 70},
    "samples 16": {"ray_samples": 16},
    "samples 14": {"ray_samples": 14},
    "samples 16, seed1": {"ray_samples": 16, "seed": 1},
}
SETS = {"s0": (0, "standard"), "s1000": (1000, "standard"), "s2000": (2000, "standard")}
SETS["hard"] = (0, "hard")


def main() -> None:
    import torch

    from fruitmap.completer import rendering
    from fruitmap.completer.parameters import CompletionParams
    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import score, wire_cases, with_params
    from fruitmap.evaluation.partial_fruit_cases import given_shapes
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", required=True)
    parser.add_argument("--settings", default=";".join(SETTINGS), help="';'-separated names")
    parser.add_argument("--sets", default=",".join(SETS))
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--fruit-meshes", help="folder of object-frame meshes: adds set 'scans'")
    parser.add_argument("--mesh-scale", type=float, default=1.0)
    args = parser.parse_args()
    sets = [s for s in args.sets.split(",") if s] + (["scans"] if args.fruit_meshes else [])
    torch.set_num_threads(args.threads)
    prior = load_prior(args.species)
    default_tolerance = rendering.JACOBIAN_TOLERANCE
    print(
        "| species | setting | set | decoder points (median) | fitted once: cases, points "
        "| median s | chamfer mm | F@5mm % | E_rot deg | E_tran mm |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for set_name in sets:
        if set_name == "scans":
            shapes = given_shapes(args.fruit_meshes, args.mesh_scale)
            cases = wire_cases(args.species, 21, 0, shapes)
        else:
            first, case_set = SETS[set_name]
            cases = wire_cases(args.species, args.count, first, case_set=case_set)
        complete(cases[0].inp, prior)  # warm-up
        for name in args.settings.split(";"):
            # "jacobian T": rendering.JACOBIAN_TOLERANCE = T (not a request parameter).
            jacobian = name.startswith("jacobian ")
            rendering.JACOBIAN_TOLERANCE = float(name.split()[1]) if jacobian else default_tolerance
            overrides = CompletionParams(**SETTINGS.get(name, {}))
            times, points, once, rows = [], [], [], []
            for case in cases:
                inp = with_params(case.inp, overrides)
                started = time.perf_counter()
                result = complete(inp, prior)
                times.append(time.perf_counter() - started)
                work = result.decoder_work
                points.append(work.forward_points + work.jacobian_points)
                if result.pose_spread is None:  # no restarts or spread refits ran
                    once.append(points[-1])
                s = score(case, result)
                rows.append(
                    (s.chamfer_mm, 100 * s.fscore, s.rotation_error_deg, s.translation_error_mm)
                )
            mean = np.array(rows).mean(axis=0)
            print(
                f"| {args.species} | {name} | {set_name} | {statistics.median(points) / 1000:.0f}k "
                f"| {len(once)}, {statistics.median(once or [0]) / 1000:.0f}k "
                f"| {statistics.median(times):.3f} | "
                + " | ".join(f"{m:.2f}" for m in mean)
                + " |",
                flush=True,
            )


if __name__ == "__main__":
    main()
