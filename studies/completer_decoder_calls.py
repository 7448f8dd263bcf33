"""Decoder rates by call size inside real completions, and a workload for a sampling profiler.

Usage: .venv/bin/python studies/completer_decoder_calls.py --species sweet_pepper
       [--count 20] [--first-case 0] [--threads 1]
       py-spy record -r 200 -f raw -o profile.raw -- .venv/bin/python \
           studies/completer_decoder_calls.py --species sweet_pepper --rounds 3

Supports decision 026 (docs/decisions/026-two-pass-tracer-not-adopted.md, "Where the time
goes"). Completes the `fruitmap bench completer` cases (wire-format input) with every call of
the bound decoder timed, and prints, over the completions fitted once (no restarts or spread
refits), the share of the wall time spent in decoder calls and the rate per point of the
forward-only and Jacobian calls binned by call size. With --rounds R the cases are completed R
more times untimed first (a longer workload for a profiler attached from outside).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

BINS = ((0, 200), (200, 1000), (1000, 4000), (4000, 20000), (20000, 10**9))


def main() -> None:
    import torch

    import fruitmap.priors.decoder as decoder_module
    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import wire_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", required=True)
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--first-case", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    prior = load_prior(args.species)
    cases = wire_cases(args.species, args.count, args.first_case)
    complete(cases[0].inp, prior)  # warm-up
    for _ in range(args.rounds):
        for case in cases:
            complete(case.inp, prior)

    calls: list[tuple[str, int, float]] = []
    bound = decoder_module.LatentBoundDecoder
    for name in ("sdf", "sdf_and_jacobians"):
        method = getattr(bound, name)

        def timed(self, points, groups=None, _method=method, _name=name):
            started = time.perf_counter()
            out = _method(self, points, groups)
            calls.append((_name, points.shape[0], time.perf_counter() - started))
            return out

        setattr(bound, name, timed)
    total_s, kept = 0.0, []
    for case in cases:
        calls.clear()
        started = time.perf_counter()
        result = complete(case.inp, prior)
        elapsed = time.perf_counter() - started
        if result.pose_spread is None:
            total_s += elapsed
            kept.extend(calls)
    decoder_s = sum(seconds for _, _, seconds in kept)
    print(
        f"{args.species}, {args.threads} thread(s): completions fitted once take {total_s:.3f} s, "
        f"{decoder_s:.3f} s of it in decoder calls ({100 * decoder_s / max(total_s, 1e-9):.0f} %)"
    )
    print("| calls | points per call | calls | points | s | µs per point |")
    print("|---|---|---|---|---|---|")
    rows = np.array([(name == "sdf", n, s) for name, n, s in kept], dtype=float).reshape(-1, 3)
    for forward, label in ((1.0, "forward"), (0.0, "Jacobian")):
        for low, high in BINS:
            sel = rows[(rows[:, 0] == forward) & (rows[:, 1] >= low) & (rows[:, 1] < high)]
            if len(sel):
                points, seconds = sel[:, 1].sum(), sel[:, 2].sum()
                print(
                    f"| {label} | {low}-{high} | {len(sel)} | {points:.0f} | {seconds:.3f} "
                    f"| {1e6 * seconds / points:.2f} |"
                )


if __name__ == "__main__":
    main()
