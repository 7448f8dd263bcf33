"""The mapper's own Prometheus metrics (the RPC ones are fruitmap.rpc.metrics').

Frames are counted as they are acknowledged. What the sessions hold (their states, the
completion queues, retries) is read from them at each scrape by a collector, so the mapping
code needs no hooks and a scrape always agrees with GetSession.
"""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Histogram
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

from fruitmap.mapper.session import SessionState
from fruitmap.rpc.metrics import LATENCY_BUCKETS_S

FRAME_STATUSES = ("integrated", "rejected", "duplicate")


class _SessionsCollector:
    """Sessions by state, completion queue and retries, summed over every session."""

    def __init__(self, sessions, completer):
        self._sessions = sessions  # a SessionRegistry
        self._completer = completer

    def collect(self):
        sessions = self._sessions.list()
        states = GaugeMetricFamily(
            "fruitmap_sessions", "Mapping sessions held, by state", labels=["state"]
        )
        for state in SessionState:
            count = sum(s.state is state for s in sessions)
            states.add_metric([state.value], count)
        yield states
        pending = sum(s.mapper.pending_completions for s in sessions)
        running = sum(s.mapper.running_completions for s in sessions)
        yield GaugeMetricFamily(
            "fruitmap_completion_queue_length",
            "Frozen fruits waiting for a completion (queued or backing off after a failure)",
            value=max(pending - running, 0),
        )
        yield GaugeMetricFamily(
            "fruitmap_completions_in_flight", "Fruits being completed now", value=running
        )
        yield CounterMetricFamily(
            "fruitmap_completion_requeues",
            "Completions put back in the queue after a transient failure (busy, unreachable)",
            value=sum(s.mapper.requeued_completions for s in sessions),
        )
        retries = CounterMetricFamily(
            "fruitmap_completer_retries",
            "Completer calls retried by the client, by reason (remote completers only)",
            labels=["reason"],
        )
        stats = getattr(self._completer, "retry_stats", None)
        retries.add_metric(["busy"], stats.retries_busy if stats else 0)
        retries.add_metric(["unavailable"], stats.retries_unavailable if stats else 0)
        yield retries


class MapperMetrics:
    """Frames by outcome and their integration time; the sessions' collector when watching."""

    def __init__(self, registry: CollectorRegistry | None = None):
        self.registry = registry if registry is not None else CollectorRegistry()
        self.frames = Counter(
            "fruitmap_frames",
            "Frames acknowledged on StreamFrames, by status",
            ["status"],
            registry=self.registry,
        )
        for status in FRAME_STATUSES:
            self.frames.labels(status)  # present at 0 before the first frame
        self.integrate_seconds = Histogram(
            "fruitmap_frame_integrate_seconds",
            "Time from a frame's decoding to its acknowledgement",
            buckets=LATENCY_BUCKETS_S,
            registry=self.registry,
        )

    def watch_sessions(self, sessions, completer=None) -> None:
        """Adds the collector that reads `sessions` (a SessionRegistry) and `completer`."""
        self.registry.register(_SessionsCollector(sessions, completer))

    def observe_frame(self, status: str, integrate_s: float | None = None) -> None:
        self.frames.labels(status).inc()
        if integrate_s is not None:
            self.integrate_seconds.observe(integrate_s)
