"""Many large CompleteRequests at once against one worker: answers and the worker's peak memory.

Usage: .venv/bin/python studies/completer_large_requests_probe.py [--calls 20] [--points 5000000]

Supports decision 021 (docs/decisions/021-request-limits.md). Starts `fruitmap serve completer
--max-concurrent 1` (8 gRPC handler threads by default; fruitmap.rpc.local_server), sends
`--calls` requests at once, each carrying `--points` float32 points (5M: 57 MiB, under the 64 MiB
limit) and the two views of the test sphere, and prints how the calls ended and the worker's
peak resident memory (sampled every 20 ms). What it shows: whether requests beyond the
concurrency limit are turned away (RESOURCE_EXHAUSTED, WORKER_BUSY) without the worker holding
all their messages at once.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections import Counter
from pathlib import Path


def _rss_mib(pid: int) -> float:
    """Resident memory of process `pid` in MiB (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def main() -> None:
    import grpc
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from completer_fixtures import sphere_input

    from fruitmap.completer.request_codec import request_from_input
    from fruitmap.rpc import arrays
    from fruitmap.rpc.local_server import LocalServer
    from fruitmap.v1 import completer_pb2_grpc

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20)
    parser.add_argument("--points", type=int, default=5_000_000)
    args = parser.parse_args()

    # SERVING comes after the warm-up completions, so the worker is idle from here on.
    with LocalServer("completer", ["--max-concurrent", "1"]) as worker:
        pid = worker._process.pid  # LocalServer keeps its process to itself; RSS needs the pid
        idle_mib = _rss_mib(pid)
        request = request_from_input(sphere_input(), request_id="large")
        rng = np.random.default_rng(0)
        points = rng.normal(scale=0.02, size=(args.points, 3)) + np.array([0.1, 0.0, 1.0])
        request.points.CopyFrom(arrays.ndarray_to_proto(points.astype(np.float32)))

        peak = [0.0]
        done = threading.Event()

        def watch() -> None:
            while not done.is_set():
                peak[0] = max(peak[0], _rss_mib(pid))
                time.sleep(0.02)

        answers: list[str] = []

        def call() -> None:
            options = [("grpc.max_send_message_length", 64 * 2**20)]
            with grpc.insecure_channel(worker.address, options=options) as channel:
                stub = completer_pb2_grpc.CompleterServiceStub(channel)
                try:
                    stub.Complete(request, timeout=120)
                    answers.append("OK")
                except grpc.RpcError as error:
                    answers.append(error.code().name)

        threading.Thread(target=watch, daemon=True).start()
        start = time.perf_counter()
        callers = [threading.Thread(target=call) for _ in range(args.calls)]
        for caller in callers:
            caller.start()
        for caller in callers:
            caller.join()
        done.set()
        print(
            f"| {args.calls} | {request.ByteSize() / 2**20:.1f} | {dict(Counter(answers))} "
            f"| {time.perf_counter() - start:.1f} | {idle_mib:.0f} | {peak[0]:.0f} |"
        )


if __name__ == "__main__":
    main()
