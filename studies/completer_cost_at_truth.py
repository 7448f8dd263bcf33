"""Is a bad fit the solver's fault or the objective's? Fit again, starting at the true pose.

Usage: .venv/bin/python studies/completer_cost_at_truth.py --species strawberry --first-case 1000
       [--count 20] [--variants full,no_depth] [--threads 2] [--starts K] [--set hard]

Supports decision 012 (docs/decisions/012-restarts-of-mostly-unseen-fruits.md). For each
`fruitmap bench completer` case (wire-format input, as the benchmark completes it) and variant,
the completer runs twice: from its own initialisation, and from the true pose with the mean
latent (`complete(..., start_T_world_object=...)`). Same rays, same points, same terms. If the
fit from the truth ends at a LOWER cost than the default fit, the default fit missed a better
minimum (initialisation or solver); if it ends HIGHER while being closer to the truth, the
objective itself prefers the wrong pose (data or prior). Prints one markdown row per case and
variant: E_rot, chamfer and final cost of both fits, and the per-term costs.

With `--starts K` the joint fit also runs from each of the K rotation hypotheses of the
initialisation (upright and K - 1 tilted by 30 degrees; the box-based centre and scale, the mean
latent), and the row adds the lowest-cost of those K fits: would a multi-start that keeps the
lowest cost find the true pose?
"""

from __future__ import annotations

import argparse


def main() -> None:
    import torch

    from fruitmap.completer.pipeline import complete, rotation_start_poses
    from fruitmap.evaluation.harness import VARIANTS, score, wire_cases, with_params
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", default="strawberry")
    parser.add_argument("--first-case", type=int, default=0)
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--variants", default="full,no_depth")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--starts", type=int, default=0, help="also fit from K hypotheses")
    parser.add_argument("--set", dest="case_set", default="standard", help="standard or hard")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    prior = load_prior(args.species)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    multi = " | lowest-cost of K starts: E_rot (deg), cost" if args.starts else ""
    print(
        "| case | visibility | variant | E_rot default / from truth (deg) "
        "| chamfer default / from truth (mm) | cost default / from truth "
        f"| terms default | terms from truth{multi} |"
    )
    print("|---|---|---|---|---|---|---|---|" + ("---|" if args.starts else ""))
    for case in wire_cases(args.species, args.count, args.first_case, case_set=args.case_set):
        for variant in variants:
            inp = with_params(case.inp, VARIANTS[variant])
            cells = []
            for start in (None, case.T_world_object):
                result = complete(inp, prior, start_T_world_object=start)
                s = score(case, result)
                cost = sum(result.term_costs.values())
                terms = " ".join(f"{k} {v:.2e}" for k, v in sorted(result.term_costs.items()))
                cells.append((s.rotation_error_deg, s.chamfer_mm, cost, terms))
            (r0, c0, k0, t0), (r1, c1, k1, t1) = cells
            extra = ""
            if args.starts:
                fits = [
                    complete(inp, prior, start_T_world_object=start)
                    for start in rotation_start_poses(inp, prior, args.starts)
                ]
                best = min(fits, key=lambda fit: sum(fit.term_costs.values()))
                rotation = score(case, best).rotation_error_deg
                extra = f" {rotation:.1f}, {sum(best.term_costs.values()):.3e} |"
            print(
                f"| {case.name} | {case.visibility:.2f} | {variant} | {r0:.1f} / {r1:.1f} "
                f"| {c0:.2f} / {c1:.2f} | {k0:.3e} / {k1:.3e} | {t0} | {t1} |{extra}",
                flush=True,
            )


if __name__ == "__main__":
    main()
