"""Where does the hard set lose a fruit's axis: at the start, or in the joint fit?

Usage: .venv/bin/python studies/completer_hard_axis_drift.py [--count 20] [--threads 1]

For each case of `fruitmap bench completer --set hard`, the completion runs as the benchmark
runs it, and every Levenberg-Marquardt solve inside it is recorded (the short points-only fits
of the rotation hypotheses, the joint fit, refits and restarts). Printed per case: the share of
the surface seen, the axis error (deg, +z against the true +z) of the hypothesis the completer
started from (the lowest-cost one), of the best hypothesis in hindsight, and of the result,
with its status. A summary line per species counts the results more than 30 degrees off by
where they went wrong: from a start within 15 degrees (the joint fit drifted), or from a start
already off.
"""

from __future__ import annotations

import argparse

import numpy as np


def _axis_error_deg(T_world_object: np.ndarray, true_z: np.ndarray) -> float:
    from fruitmap.geometry import sim3

    _, R, _ = sim3.split(T_world_object)
    return float(np.degrees(np.arccos(np.clip(R[:, 2] @ true_z, -1.0, 1.0))))


def main() -> None:
    import torch

    import fruitmap.completer.pipeline as pipeline
    from fruitmap.completer import lm
    from fruitmap.evaluation.harness import score, wire_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--species", nargs="+", default=["sweet_pepper", "strawberry"])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    solves: list[tuple[int, float, np.ndarray]] = []
    solve_steps = lm.solve_steps

    def recording_solve_steps(problem, state, settings, stop_check=None):
        result = yield from solve_steps(problem, state, settings, stop_check)
        solves.append((settings.max_iterations, result.cost, result.state.T_world_object))
        return result

    # Every solve, one by one (lm.solve) or in lock-step (lockstep.py), runs lm.solve_steps.
    lm.solve_steps = recording_solve_steps
    print("| case | seen | chosen start | best start | result | status |")
    print("|---|---|---|---|---|---|")
    for species in args.species:
        prior = load_prior(species)
        hypothesis_iterations = pipeline.resolved_params(
            species, pipeline.CompletionParams(), getattr(prior, "definition", None)
        ).hypothesis_iterations
        drifted = started_off = 0
        for case in wire_cases(species, args.count, case_set="hard"):
            solves.clear()
            result = pipeline.complete(case.inp, prior)
            true_z = case.T_world_object[:3, 2]
            starts = [(cost, T) for iters, cost, T in solves if iters == hypothesis_iterations]
            chosen = _axis_error_deg(min(starts, key=lambda s: s[0])[1], true_z) if starts else 0
            best = min((_axis_error_deg(T, true_z) for _, T in starts), default=0.0)
            final = score(case, result).rotation_error_deg
            if final > 30.0:
                drifted += chosen <= 15.0
                started_off += chosen > 15.0
            print(
                f"| {case.name} | {100 * case.visibility:.0f} % | {chosen:.1f} | {best:.1f} | "
                f"{final:.1f} | {result.status.value} |",
                flush=True,
            )
        print(
            f"| {species}: results > 30 deg off | | from a start within 15 deg: {drifted} | "
            f"from a start beyond: {started_off} | | |"
        )


if __name__ == "__main__":
    main()
