"""A/B of two priors or two parameter sets on the benchmark cases, interleaved per case.

Usage: .venv/bin/python studies/completer_ab.py --species sweet_pepper [--first-case 0]
       [--count 20] [--repeats 3] [--prior-a FILE] [--prior-b FILE]
       [--params-a JSON] [--params-b JSON] [--threads 2] [--set hard]
       [--jacobian-tolerance-a T] [--jacobian-tolerance-b T]
       [--fruit-meshes DIR [--mesh-scale S]]

Supports decisions 010 (latent weight), 011 (CPU sampling and LM stop), 012 (restarts), 018
(decoder size) and 034 (Jacobian tolerance) in docs/decisions/. This host's speed drifts by up
to 30 % within minutes, so two benchmark runs one after the other can differ more than the
change under test. Here every case is completed A, B, A, B, ... (`--repeats` times each, in
one process, wire-format input as in `fruitmap bench completer`); the drift hits both arms
alike. Prints one markdown row
per arm: median and mean time per fruit (each fruit's median over the repeats), the median of
the per-case time ratios B / A, median LM iterations, and the mean (median) chamfer,
F-score@5mm, E_rot and E_tran. Priors default to the shipped one; params are CompletionParams
overrides, e.g. '{"relative_decrease_tolerance": 0.01}'.
"""

from __future__ import annotations

import argparse
import json
import statistics

import numpy as np


def main() -> None:
    import torch

    from fruitmap.completer import rendering
    from fruitmap.completer.parameters import CompletionParams
    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import score, wire_cases, with_params
    from fruitmap.evaluation.partial_fruit_cases import given_shapes
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", default="sweet_pepper")
    parser.add_argument("--first-case", type=int, default=0)
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    for arm in ("a", "b"):
        parser.add_argument(f"--prior-{arm}", help="prior name or file (default: shipped)")
        parser.add_argument(f"--params-{arm}", default="{}", help="CompletionParams overrides")
        parser.add_argument(
            f"--jacobian-tolerance-{arm}",
            type=float,
            help="rendering.JACOBIAN_TOLERANCE (not a request parameter; default: the module's)",
        )
    parser.add_argument("--set", dest="case_set", default="standard", help="standard or hard")
    parser.add_argument("--fruit-meshes", help="true shapes from this folder (imported scans)")
    parser.add_argument("--mesh-scale", type=float, default=1.0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    arms = {}
    for arm in ("a", "b"):
        prior = load_prior(getattr(args, f"prior_{arm}") or args.species)
        arms[arm] = (prior, CompletionParams(**json.loads(getattr(args, f"params_{arm}"))))
    shapes = given_shapes(args.fruit_meshes, args.mesh_scale) if args.fruit_meshes else None
    cases = wire_cases(args.species, args.count, args.first_case, shapes, case_set=args.case_set)
    default_tolerance = rendering.JACOBIAN_TOLERANCE

    def run(case, arm):
        prior, params = arms[arm]
        tolerance = getattr(args, f"jacobian_tolerance_{arm}")
        rendering.JACOBIAN_TOLERANCE = default_tolerance if tolerance is None else tolerance
        return complete(with_params(case.inp, params), prior)

    for arm in arms:  # untimed warm-up: lazy imports, caches, thread pools
        run(cases[0], arm)
    rows: dict[str, list] = {"a": [], "b": []}
    for case in cases:
        times: dict[str, list] = {"a": [], "b": []}
        last = {}
        for _ in range(args.repeats):
            for arm in arms:
                last[arm] = run(case, arm)
                times[arm].append(last[arm].timings["total_s"])
        for arm, result in last.items():
            s = score(case, result)
            rows[arm].append(
                (
                    statistics.median(times[arm]),
                    result.iterations,
                    s.chamfer_mm,
                    100.0 * s.fscore,
                    s.rotation_error_deg,
                    s.translation_error_mm,
                )
            )
    a, b = np.array(rows["a"]), np.array(rows["b"])
    ratio = float(np.median(b[:, 0] / a[:, 0]))
    print(
        "| arm | prior | params | median s / fruit | mean s / fruit | B / A time | iterations "
        "| chamfer mm | F@5mm % | E_rot deg | E_tran mm |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for arm, values, shown_ratio in (("A", a, 1.0), ("B", b, ratio)):
        prior_name = getattr(args, f"prior_{arm.lower()}") or "shipped"
        params = getattr(args, f"params_{arm.lower()}")
        accuracy = " | ".join(
            f"{values[:, i].mean():.2f} ({np.median(values[:, i]):.2f})" for i in range(2, 6)
        )
        print(
            f"| {arm} | {prior_name} | `{params}` | {np.median(values[:, 0]):.3f} "
            f"| {values[:, 0].mean():.3f} | {shown_ratio:.3f} | {np.median(values[:, 1]):.0f} "
            f"| {accuracy} |"
        )


if __name__ == "__main__":
    main()
