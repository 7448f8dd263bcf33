"""Load and fault drills of the completer workers, through the robots' client.

`completer_load` sends `requests` completions of the benchmark's partial fruits at once (one
thread each) through one round-robin `CompleterClient` to `workers` real `fruitmap serve
completer` processes, and the same requests one after another to one worker, as the baseline.
With `kills` > 0, one worker is SIGKILLed at random moments of the concurrent run and restarted
a second later, `kills` times. Every request must complete (the client's retries: back-off with
jitter within the call's budget, fruitmap.rpc.retry); the counts, the errors by reason and both
wall times are returned.
"""

from __future__ import annotations

import random
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

from fruitmap.rpc.local_server import LocalServer


def completer_load(
    *,
    requests: int = 200,
    workers: int = 2,
    species: str = "sweet_pepper",
    distinct_cases: int = 10,
    kills: int = 0,
    seed: int = 0,
    budget_s: float = 600.0,
) -> dict:
    from fruitmap.clients.completer_client import CompleterClient
    from fruitmap.evaluation.harness import wire_cases

    inputs = [case.inp for case in wire_cases(species, distinct_cases)]
    servers = [LocalServer("completer").start() for _ in range(workers)]
    try:
        sequential_s = None
        if kills == 0:
            with CompleterClient(servers[0].address, timeout_s=budget_s) as client:
                start = time.perf_counter()
                for i in range(requests):
                    client.complete(inputs[i % len(inputs)])
                sequential_s = time.perf_counter() - start
        with CompleterClient([s.address for s in servers], timeout_s=budget_s) as client:
            outcome, concurrent_s, killed = _concurrent(
                client, inputs, requests, servers, kills, seed
            )
            stats = client.retry_stats
    finally:
        for server in servers:
            server.stop()
    return {
        "requests": requests,
        "workers": workers,
        "species": species,
        "kills": killed,
        "completed": outcome.get("completed", 0),
        "failed": requests - outcome.get("completed", 0),
        "failures_by_reason": {k: v for k, v in outcome.items() if k != "completed"},
        "concurrent_wall_s": concurrent_s,
        "sequential_one_worker_wall_s": sequential_s,
        "retries_busy": stats.retries_busy,
        "retries_unavailable": stats.retries_unavailable,
    }


def _concurrent(client, inputs, requests: int, servers, kills: int, seed: int):
    outcome: Counter = Counter()
    lock = threading.Lock()
    done = threading.Event()
    killed: list[float] = []
    barrier = threading.Barrier(requests)

    def one(i: int) -> None:
        barrier.wait()
        try:
            client.complete(inputs[i % len(inputs)])
            key = "completed"
        except Exception as error:  # counted by reason: the drill reports, never raises
            key = getattr(error, "reason", type(error).__name__)
        with lock:
            outcome[key] += 1

    def killer() -> None:
        rng = random.Random(seed)
        victim = servers[0]
        while not done.is_set() and len(killed) < kills:
            if done.wait(rng.uniform(1.0, 4.0)):
                return
            victim.kill()
            killed.append(time.perf_counter())
            time.sleep(1.0)
            victim.start()

    threads = [threading.Thread(target=killer, daemon=True)] if kills else []
    start = time.perf_counter()
    for thread in threads:
        thread.start()
    with ThreadPoolExecutor(requests) as pool:
        list(pool.map(one, range(requests)))
    wall_s = time.perf_counter() - start
    done.set()
    for thread in threads:
        thread.join()
    return dict(outcome), wall_s, len(killed)
