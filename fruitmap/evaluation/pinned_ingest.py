"""One ingest run of `fruitmap bench mapper` in a process of its own, for runs pinned to CPUs.

`fruitmap bench mapper --grpc` compares the embedded mapper and a mapper server with the robot
client on a core of its own: the mapper (embedded, or the server) on CPU 0, the client on
CPU 1, as a robot's computer and a mapper's host would be. Pinning is per process (threads
inherit it when they start), so each side runs here, started with its affinity set:

    python -m fruitmap.evaluation.pinned_ingest embedded DATASET
    python -m fruitmap.evaluation.pinned_ingest stream DATASET ADDRESS SESSION

Each prints one JSON object: {"fps": frames per second, "cpu_ms_per_frame": this process}.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time


def run_pinned(cpus: set[int], *args: str) -> dict:
    """Runs this module with `args` in a new process pinned to `cpus`; its JSON result."""
    done = subprocess.run(
        [sys.executable, "-m", "fruitmap.evaluation.pinned_ingest", *args],
        preexec_fn=lambda: os.sched_setaffinity(0, cpus),
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"pinned ingest {args[0]} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str]) -> int:
    from fruitmap.evaluation.mapper_benchmark import MapperBenchmark
    from fruitmap.sequence import Sequence

    mode, dataset = argv[0], argv[1]
    benchmark = MapperBenchmark(dataset, repeats=1)
    cpu = time.process_time()
    if mode == "embedded":
        fps = benchmark._ingest(Sequence(dataset)).fps
    elif mode == "stream":
        (fps,) = benchmark._streamed(argv[2], [argv[3]])
    else:
        raise SystemExit(f"unknown mode {mode!r}: embedded or stream")
    frames = len(Sequence(dataset))
    cpu_ms = 1e3 * (time.process_time() - cpu) / frames
    print(json.dumps({"fps": fps, "cpu_ms_per_frame": cpu_ms}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
