"""Measures how torch work on the main thread slows completions on another thread.

Usage: .venv/bin/python studies/openmp_team_effect.py [--threads 2] [--repeats 5]

Supports decision 020 (docs/decisions/020-completion-threads.md).

Each repeat starts two fresh interpreters that complete the first 4 sweet-pepper bench cases on a
second thread (like a worker's completion thread): in one the main thread never ran torch work,
in the other it first built the prior's mean-shape mesh (what the worker's warm-up once did on
the main thread). Prints the median over repeats of each process's median time per completion.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

CHILD = r"""
import json, statistics, sys, threading, time
import torch
torch.set_num_threads(int(sys.argv[1]))
from fruitmap.completer.pipeline import complete
from fruitmap.evaluation.harness import wire_cases
from fruitmap.priors.meshing import mesh_from_latent
from fruitmap.priors.prior import load_prior
prior = load_prior("sweet_pepper")
inputs = [case.inp for case in wire_cases("sweet_pepper", 4)]
if sys.argv[2] == "main-op-first":
    # What the worker's warm-up once did on the main thread before serving from another one.
    mesh_from_latent(prior, prior.latent_mean, prior.radius_bound_m / 10)
out = {}
def work():
    complete(inputs[0], prior)
    times = []
    for inp in inputs:
        start = time.perf_counter(); complete(inp, prior); times.append(time.perf_counter() - start)
    out["complete_s"] = statistics.median(times)
thread = threading.Thread(target=work); thread.start(); thread.join()
print(json.dumps(out))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    results: dict[str, list[dict]] = {"main-idle": [], "main-op-first": []}
    for _ in range(args.repeats):
        for mode in results:
            child = [sys.executable, "-c", CHILD, str(args.threads), mode]
            done = subprocess.run(child, capture_output=True, text=True, check=True)
            results[mode].append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f"torch threads {args.threads}, {args.repeats} fresh processes per row, medians")
    print("| main thread before the completion thread | median s / completion |")
    print("|---|---|")
    for mode, rows in results.items():
        print(f"| {mode} | {statistics.median(r['complete_s'] for r in rows):.3f} |")


if __name__ == "__main__":
    main()
