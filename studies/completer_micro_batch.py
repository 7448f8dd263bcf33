"""Several fruits' joint fits in lock-step against one after another: what a micro-batch buys.

Usage: .venv/bin/python studies/completer_micro_batch.py --species sweet_pepper
       [--count 20] [--batch 4] [--repeats 3] [--threads 1]

Supports decision 037 (docs/decisions/037-no-micro-batching-of-fruits.md). A worker could take
several queued fruits at once and decode their fits together, as the restarts of one fruit
already are (lockstep.py, decision 033). This measures the best case of that on the step that
dominates a completion: the first joint fit of each of the benchmark set's fruits (wire-format
input, initialised as `complete` initialises them), in batches of `--batch` fruits, either one
after another (`lm.solve` each) or in lock-step (`lockstep.solve_together` over the batch's
problems: one decoder call per tracing step for all of the batch's rays, one Jacobian call).
The arms alternate per batch and repeat; prints the median over batches of the batch's wall
time in each arm, their ratio, the decoder calls per batch, and the largest difference between
the two arms' fitted poses (the decoder's float rounding in other batch sizes).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main() -> None:
    import torch
    from threadpoolctl import threadpool_limits

    from fruitmap.completer import lm, lockstep, pipeline
    from fruitmap.completer.decoder_work import counting
    from fruitmap.evaluation.harness import wire_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", required=True)
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    prior = load_prior(args.species)
    cases = wire_cases(args.species, args.count, 0)
    pipeline.complete(cases[0].inp, prior)  # warm-up

    fits = []  # (problem, start state, LM settings) per fruit, as _complete builds them
    for case in cases:
        fruit = pipeline._Fruit.of(case.inp, prior, "cpu")
        inp = pipeline._cropped(case.inp, fruit.params)
        initial = pipeline._initialise(inp, fruit, None, None)
        solver = pipeline._joint_solver(inp, fruit, initial, None)
        fits.append((solver.problem, initial.state, solver.settings))

    def one_by_one(batch):
        results = []
        for problem, state, settings in batch:
            problem.place_samples(state)
            results.append(lm.solve(problem, state, settings))
        return results

    def together(batch):
        problems = [lockstep.copies(problem, 1)[0] for problem, _, _ in batch]
        for problem, (_, state, _) in zip(problems, batch, strict=True):
            problem.place_samples(state)
        states = [state for _, state, _ in batch]
        return lockstep.solve_together(problems, states, batch[0][2])

    print(
        "| species | threads | fruits per batch | batches | s per batch, one by one "
        "| s per batch, lock-step | lock-step / one by one | decoder calls, one by one "
        "| decoder calls, lock-step | largest pose difference |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for first in range(0, len(fits) - args.batch + 1, args.batch):
        batch = fits[first : first + args.batch]
        seconds = {"one by one": [], "lock-step": []}
        calls, results = {}, {}
        for _ in range(args.repeats):
            for name, run in (("one by one", one_by_one), ("lock-step", together)):
                # One BLAS thread, as complete() runs the solver (decision 020).
                with threadpool_limits(limits=1, user_api="blas"), counting() as work:
                    started = time.perf_counter()
                    results[name] = run(batch)
                    seconds[name].append(time.perf_counter() - started)
                calls[name] = work.forward_calls + work.jacobian_calls
        moved = max(
            float(np.max(np.abs(a.state.T_world_object - b.state.T_world_object)))
            for a, b in zip(results["one by one"], results["lock-step"], strict=True)
        )
        a, b = (statistics.median(seconds[n]) for n in ("one by one", "lock-step"))
        rows.append((a, b, b / a, calls["one by one"], calls["lock-step"], moved))
    r = np.array(rows)
    print(
        f"| {args.species} | {args.threads} | {args.batch} | {len(rows)} "
        f"| {np.median(r[:, 0]):.3f} | {np.median(r[:, 1]):.3f} | {np.median(r[:, 2]):.3f} "
        f"| {np.median(r[:, 3]):.0f} | {np.median(r[:, 4]):.0f} | {r[:, 5].max():.1e} |"
    )


if __name__ == "__main__":
    main()
