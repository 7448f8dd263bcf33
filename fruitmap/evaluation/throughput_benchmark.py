"""Completions per second of completer workers, quiet and beside a competing process.

A configuration is `workers` real `fruitmap serve completer` processes (fruitmap.rpc.local_server),
each with `--max-concurrent SLOTS --torch-threads THREADS`, written WxSxT. For each
configuration and load the workers are started and sent one warm-up completion per slot (neither
timed), then `requests` completions of the benchmark's partial fruits go through one round-robin
`CompleterClient`, exactly workers x slots of them in flight at a time. Under the "contended"
load a `CpuBurner` (pure-Python busy loops, one core each, in their own processes) runs from just
before the timed requests to just after them, and reports how much work it got done, so the table
shows that it really competed. `ThroughputBenchmark(config).run()` returns a `ThroughputReport`;
its `write(out)` saves throughput.json and throughput.md.
"""

from __future__ import annotations

import json
import os
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fruitmap.errors import InvalidArgumentError
from fruitmap.evaluation.cpu_burner import CpuBurner
from fruitmap.evaluation.provenance import provenance
from fruitmap.rpc.local_server import LocalServer

LOADS = ("quiet", "contended")


@dataclass(frozen=True)
class WorkerConfig:
    """`workers` completer processes of `slots` completions at once, `threads` torch threads
    each completion."""

    workers: int
    slots: int
    threads: int

    @classmethod
    def parse(cls, text: str) -> WorkerConfig:
        """'2x1x2' -> WorkerConfig(2, 1, 2); InvalidArgumentError (BAD_ARG) otherwise."""
        parts = text.strip().lower().split("x")
        if len(parts) != 3 or not all(part.isdigit() for part in parts):
            raise InvalidArgumentError(
                f"configuration {text!r} is not WORKERSxSLOTSxTHREADS, e.g. 2x1x2",
                reason="BAD_ARG",
            )
        config = cls(*(int(part) for part in parts))
        config.check()
        return config

    def check(self) -> None:
        if min(self.workers, self.slots, self.threads) < 1:
            raise InvalidArgumentError(
                f"configuration {self}: workers, slots and threads must each be >= 1",
                reason="BAD_ARG",
            )

    @property
    def in_flight(self) -> int:
        """Requests kept in flight: one a slot."""
        return self.workers * self.slots

    def server_args(self) -> list[str]:
        return ["--max-concurrent", str(self.slots), "--torch-threads", str(self.threads)]

    def __str__(self) -> str:
        return f"{self.workers}x{self.slots}x{self.threads}"


DEFAULT_CONFIGS = tuple(
    WorkerConfig(*triple) for triple in ((1, 1, 1), (1, 1, 2), (1, 2, 1), (2, 1, 1), (2, 1, 2))
)


def parse_configs(text: str) -> tuple[WorkerConfig, ...]:
    """'1x1x1,2x1x2' -> the configurations, in order."""
    configs = tuple(WorkerConfig.parse(part) for part in text.split(",") if part.strip())
    if not configs:
        raise InvalidArgumentError(
            f"--configs {text!r}: give WORKERSxSLOTSxTHREADS, comma-separated, e.g. 1x1x1,2x1x2",
            reason="BAD_ARG",
        )
    return configs


def parse_loads(text: str) -> tuple[str, ...]:
    """'quiet,contended' -> the load names, checked."""
    loads = tuple(part.strip() for part in text.split(",") if part.strip())
    if not loads or any(load not in LOADS for load in loads):
        raise InvalidArgumentError(
            f"--loads {text!r}: comma-separated, each one of {', '.join(LOADS)}", reason="BAD_ARG"
        )
    return loads


@dataclass(frozen=True)
class ThroughputConfig:
    """What to run; every option of `fruitmap bench throughput` but the output folder."""

    configs: tuple[WorkerConfig, ...] = DEFAULT_CONFIGS
    loads: tuple[str, ...] = LOADS
    requests: int = 24
    repeats: int = 1  # the grid measured this many times in turn (host drift hits every row)
    species: str = "sweet_pepper"
    distinct_cases: int = 10
    burner_processes: int = 1
    timeout_s: float = 600.0  # one completion's budget, retries included (CompleterClient)

    def check(self) -> None:
        """InvalidArgumentError (BAD_ARG) for options that cannot make a benchmark."""
        if not self.configs:
            parse_configs("")  # raises, saying what --configs takes
        for config in self.configs:
            config.check()
        parse_loads(",".join(self.loads))
        if min(self.requests, self.repeats, self.distinct_cases, self.burner_processes) < 1:
            raise InvalidArgumentError(
                f"--requests ({self.requests}), --repeats ({self.repeats}), --distinct-cases "
                f"({self.distinct_cases}) and --burner-processes ({self.burner_processes}) must "
                "each be >= 1",
                reason="BAD_ARG",
            )
        if not self.timeout_s > 0:
            raise InvalidArgumentError(f"timeout_s {self.timeout_s} must be > 0", reason="BAD_ARG")

    def command(self, out: str | Path | None = None) -> str:
        """The command line of this configuration, every option spelled out."""
        parts = ["fruitmap bench throughput", f"--configs {','.join(map(str, self.configs))}"]
        parts += [f"--loads {','.join(self.loads)}", f"--requests {self.requests}"]
        parts += [f"--repeats {self.repeats}"]
        parts += [f"--species {self.species}", f"--distinct-cases {self.distinct_cases}"]
        parts += [f"--burner-processes {self.burner_processes}"]
        if out is not None:
            parts.append(f"--out {out}")
        return " ".join(parts)


@dataclass
class ThroughputRun:
    """One configuration under one load: the timed batch of requests."""

    workers: int
    slots: int
    threads: int
    load: str
    requests: int
    completed: int
    failures_by_reason: dict[str, int]
    wall_s: float
    latencies_s: list[float]  # client-side, of the completed requests, in the order they ran
    retries_busy: int  # RESOURCE_EXHAUSTED answers the client retried (timed batch only)
    retries_unavailable: int
    cores: int
    loadavg_before: tuple[float, float, float]  # os.getloadavg() as the run began
    warm_up_failures_by_reason: dict[str, int]
    burner_processes: int = 0
    burner_iterations_per_s: float | None = None  # contended runs only
    repeat: int = 0  # which pass over the grid (ThroughputConfig.repeats)

    @property
    def config(self) -> str:
        return f"{self.workers}x{self.slots}x{self.threads}"

    @property
    def failed(self) -> int:
        return self.requests - self.completed

    @property
    def completions_per_s(self) -> float:
        return self.completed / self.wall_s if self.wall_s > 0 else float("nan")

    @property
    def completions_per_s_per_core(self) -> float:
        return self.completions_per_s / self.cores

    @property
    def median_latency_s(self) -> float:
        return float(np.median(self.latencies_s)) if self.latencies_s else float("nan")

    @property
    def p90_latency_s(self) -> float:
        return float(np.percentile(self.latencies_s, 90)) if self.latencies_s else float("nan")

    def to_json(self) -> dict[str, Any]:
        return {
            "config": self.config,
            **asdict(self),
            "failed": self.failed,
            "completions_per_s": self.completions_per_s,
            "completions_per_s_per_core": self.completions_per_s_per_core,
            "median_latency_s": self.median_latency_s,
            "p90_latency_s": self.p90_latency_s,
        }


@dataclass
class ThroughputReport:
    config: ThroughputConfig
    provenance: dict[str, str]  # fruitmap.evaluation.provenance of the run
    cores: int
    duration_s: float
    runs: list[ThroughputRun]

    def to_json(self, out: str | Path | None = None) -> dict[str, Any]:
        """throughput.json; `out`, the folder it is written to, completes the command line."""
        config = asdict(self.config)
        config["configs"] = [str(c) for c in self.config.configs]
        return {
            **self.provenance,
            "command": self.config.command(out),
            "config": config,
            "cores": self.cores,
            "duration_s": self.duration_s,
            "runs": [run.to_json() for run in self.runs],
        }

    def markdown(self, out: str | Path | None = None) -> str:
        return markdown_table(self.runs) + (
            f"\nCommand: `{self.config.command(out)}` ({self.provenance['machine']}, "
            f"{self.cores} cores usable, {self.config.requests} requests a row and repeat, "
            f"{self.config.species}; {self.provenance['date']}, commit "
            f"{self.provenance['git_commit'] or 'unknown'}).\n"
        )

    def write(self, out: str | Path) -> tuple[Path, Path]:
        """Saves OUT/throughput.json and OUT/throughput.md; their paths."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        json_path, markdown_path = out / "throughput.json", out / "throughput.md"
        json_path.write_text(json.dumps(self.to_json(out), indent=2))
        markdown_path.write_text(self.markdown(out))
        return json_path, markdown_path


def markdown_table(runs: list[ThroughputRun]) -> str:
    """One row per configuration and load: completions/s the median over the repeats (with
    their range), latencies over every request of the repeats, retries and failures summed."""
    lines = [
        "| workers | slots | threads | load | completions/s (range) | completions/s/core "
        "| median latency s | p90 latency s | busy retries | failures | burner it/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple[str, str], list[ThroughputRun]] = {}
    for run in runs:
        groups.setdefault((run.config, run.load), []).append(run)
    for group in groups.values():
        first = group[0]
        rates = [run.completions_per_s for run in group]
        rate = float(np.median(rates))
        spread = f" ({min(rates):.3f}-{max(rates):.3f})" if len(group) > 1 else ""
        latencies = [latency for run in group for latency in run.latencies_s]
        median = float(np.median(latencies)) if latencies else float("nan")
        p90 = float(np.percentile(latencies, 90)) if latencies else float("nan")
        reasons: Counter = Counter()
        for run in group:
            reasons.update(run.failures_by_reason)
        failed = sum(run.failed for run in group)
        reason_text = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items()))
        burners = [r.burner_iterations_per_s for r in group if r.burner_iterations_per_s]
        burner = f"{float(np.median(burners)):.3g}" if burners else "-"
        lines.append(
            f"| {first.workers} | {first.slots} | {first.threads} | {first.load} "
            f"| {rate:.3f}{spread} | {rate / first.cores:.3f} | {median:.2f} | {p90:.2f} "
            f"| {sum(run.retries_busy for run in group)} "
            f"| {failed}{f' ({reason_text})' if reason_text else ''} | {burner} |"
        )
    return "\n".join(lines) + "\n"


class ThroughputBenchmark:
    """`ThroughputBenchmark(config).run()`: every configuration under every load, in turn."""

    def __init__(self, config: ThroughputConfig, progress: Callable[[str], None] | None = None):
        config.check()
        self.config = config
        self.progress = progress or (lambda _line: None)

    def run(self) -> ThroughputReport:
        from fruitmap.evaluation.harness import wire_cases

        source = provenance()
        started = time.perf_counter()
        inputs = [case.inp for case in wire_cases(self.config.species, self.config.distinct_cases)]
        runs = []
        for repeat in range(self.config.repeats):
            for config in self.config.configs:
                for load in self.config.loads:
                    run = self._measure(config, load, inputs)
                    run.repeat = repeat
                    runs.append(run)
                    self.progress(
                        f"{config} {load} (repeat {repeat + 1}): {run.completions_per_s:.3f} "
                        f"completions/s, median {run.median_latency_s:.2f} s, {run.failed} "
                        f"failed, {run.retries_busy} busy retries"
                    )
        return ThroughputReport(self.config, source, _cores(), time.perf_counter() - started, runs)

    def _measure(self, config: WorkerConfig, load: str, inputs: list) -> ThroughputRun:
        from fruitmap.clients.completer_client import CompleterClient

        loadavg_before = os.getloadavg()
        servers = [
            LocalServer("completer", config.server_args(), startup_timeout_s=300.0)
            for _ in range(config.workers)
        ]
        try:
            # All start at once (the waits overlap); none of it is timed.
            for server in servers:
                server.start(wait=False)
            for server in servers:
                server.wait_serving()
            addresses = [server.address for server in servers]
            with CompleterClient(addresses, timeout_s=self.config.timeout_s) as client:
                warm_up, _ = send_batch(client, inputs, config.in_flight, config.in_flight)
                busy_before = client.retry_stats.retries_busy
                unavailable_before = client.retry_stats.retries_unavailable
                burner = CpuBurner(self.config.burner_processes) if load == "contended" else None
                with burner or nullcontext():
                    outcomes, wall_s = send_batch(
                        client, inputs, self.config.requests, config.in_flight
                    )
                stats = client.retry_stats
        finally:
            for server in servers:
                server.stop(timeout_s=60.0)
        return ThroughputRun(
            workers=config.workers,
            slots=config.slots,
            threads=config.threads,
            load=load,
            requests=self.config.requests,
            completed=sum(reason is None for _, reason in outcomes),
            failures_by_reason=_reasons(outcomes),
            wall_s=wall_s,
            latencies_s=[latency for latency, reason in outcomes if reason is None],
            retries_busy=stats.retries_busy - busy_before,
            retries_unavailable=stats.retries_unavailable - unavailable_before,
            cores=_cores(),
            loadavg_before=loadavg_before,
            warm_up_failures_by_reason=_reasons(warm_up),
            burner_processes=0 if burner is None else burner.processes,
            burner_iterations_per_s=None if burner is None else burner.iterations_per_s,
        )


def send_batch(
    client, inputs: list, requests: int, in_flight: int
) -> tuple[list[tuple[float, str | None]], float]:
    """`requests` completions of `inputs` in turn, `in_flight` at a time: ((latency s, failure
    reason or None) per request, wall time s of the whole batch)."""

    def one(index: int) -> tuple[float, str | None]:
        start = time.perf_counter()
        try:
            client.complete(inputs[index % len(inputs)])
            reason = None
        except Exception as error:  # counted by reason: the benchmark reports, never raises
            reason = getattr(error, "reason", type(error).__name__)
        return time.perf_counter() - start, reason

    start = time.perf_counter()
    with ThreadPoolExecutor(in_flight) as pool:
        outcomes = list(pool.map(one, range(requests)))
    return outcomes, time.perf_counter() - start


def _reasons(outcomes: list[tuple[float, str | None]]) -> dict[str, int]:
    return dict(Counter(reason for _, reason in outcomes if reason is not None))


def _cores() -> int:
    """The CPUs this process may run on (its affinity, not the machine's count)."""
    return len(os.sched_getaffinity(0))
