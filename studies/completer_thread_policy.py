"""Completions per second of 1 or 2 completer workers with 1 or 2 torch threads and 1 or 2
slots each, on a quiet host and beside a process that keeps one core busy (a shared
Kubernetes node).

    .venv/bin/python studies/completer_thread_policy.py [FRUITS_PER_SPECIES [REPEATS]]

Each configuration starts its workers (`fruitmap serve completer --torch-threads T
--max-concurrent S`, each in its own process, warmed up), then completes the benchmark's first
FRUITS_PER_SPECIES partial fruits of both species through one round-robin CompleterClient, one
caller per slot, and reports the wall time. The contended runs start a CPU burner (a Python
loop in its own process) before the workers and stop it after. Every configuration runs once
per round, REPEATS rounds; prints the medians as a markdown table.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

from fruitmap.clients.completer_client import CompleterClient
from fruitmap.evaluation.harness import wire_cases
from fruitmap.rpc.local_server import LocalServer

SPECIES = ("sweet_pepper", "strawberry")
# (workers, slots per worker, torch threads per completion)
CONFIGURATIONS = [(1, 1, 1), (1, 1, 2), (2, 1, 1), (2, 1, 2), (1, 2, 1)]


def completions_per_s(inputs, workers: int, slots: int, threads: int) -> tuple[float, float]:
    """(completions per second, median seconds per completion) of one configuration."""
    args = ["--torch-threads", str(threads), "--max-concurrent", str(slots)]
    servers = [LocalServer("completer", args).start() for _ in range(workers)]
    try:
        with CompleterClient([s.address for s in servers], timeout_s=600) as client:

            def timed(inp) -> float:
                start = time.perf_counter()
                client.complete(inp)
                return time.perf_counter() - start

            start = time.perf_counter()
            with ThreadPoolExecutor(max_workers=workers * slots) as pool:
                seconds = list(pool.map(timed, inputs))
            wall = time.perf_counter() - start
    finally:
        for server in servers:
            server.stop()
    return len(inputs) / wall, statistics.median(seconds)


def main() -> None:
    per_species = int(sys.argv[1]) if len(sys.argv) > 1 else 4
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    inputs = [case.inp for species in SPECIES for case in wire_cases(species, per_species)]
    runs: dict[tuple, list[tuple[float, float]]] = {}
    for _ in range(repeats):  # every configuration once per round: drifts hit all alike
        for contended in (False, True):
            burner = None
            if contended:
                burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            try:
                for configuration in CONFIGURATIONS:
                    result = completions_per_s(inputs, *configuration)
                    runs.setdefault((contended, *configuration), []).append(result)
                    print(contended, configuration, f"{result[0]:.2f}/s", flush=True)
            finally:
                if burner is not None:
                    burner.kill()
                    burner.wait()
    print()
    print(f"{len(inputs)} completions ({per_species} per species) a run, {repeats} runs: medians")
    print()
    print("| host | workers | slots each | torch threads each | completions / s | median s each |")
    print("|---|---|---|---|---|---|")
    for (contended, workers, slots, threads), results in runs.items():
        rate = statistics.median(r[0] for r in results)
        seconds = statistics.median(r[1] for r in results)
        host = "one core busy" if contended else "quiet"
        print(f"| {host} | {workers} | {slots} | {threads} | {rate:.2f} | {seconds:.2f} |")


if __name__ == "__main__":
    main()
