"""The completer's own Prometheus metrics (the RPC ones are fruitmap.rpc.metrics')."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from fruitmap.rpc.metrics import LATENCY_BUCKETS_S

# Result timing key -> phase label (fruitmap.completer.types.CompletionResult.timings).
PHASES = {"initialise_s": "initialise", "optimise_s": "optimise", "mesh_s": "mesh"}


class CompleterMetrics:
    """Completion phases, slots in use, refused callers, work budgets exceeded."""

    def __init__(self, registry: CollectorRegistry | None = None):
        self.registry = registry if registry is not None else CollectorRegistry()
        self.phase_seconds = Histogram(
            "fruitmap_completion_phase_seconds",
            "Time of each phase of a finished completion",
            ["phase"],
            buckets=LATENCY_BUCKETS_S,
            registry=self.registry,
        )
        self.in_flight = Gauge(
            "fruitmap_completions_in_flight",
            "Completions running now (at most --max-concurrent)",
            registry=self.registry,
        )
        self.waiting = Gauge(
            "fruitmap_completion_callers_waiting",
            "Callers refused as busy that are expected back (the worker's queue)",
            registry=self.registry,
        )
        self.rejected_busy = Counter(
            "fruitmap_completions_rejected_busy",
            "Completions refused with RESOURCE_EXHAUSTED WORKER_BUSY (every slot in use)",
            registry=self.registry,
        )
        self.budget_exceeded = Counter(
            "fruitmap_completions_work_budget_exceeded",
            "Completions stopped at the work budget (RESOURCE_EXHAUSTED WORK_BUDGET_EXCEEDED)",
            registry=self.registry,
        )

    def watch_slots(self, slots) -> None:
        """The gauges read `slots` (WorkerSlots) at each scrape."""
        self.in_flight.set_function(lambda: slots.active)
        self.waiting.set_function(lambda: slots.waiting)

    def observe_timings(self, timings: dict[str, float]) -> None:
        for key, phase in PHASES.items():
            if key in timings:
                self.phase_seconds.labels(phase).observe(timings[key])
