"""Prometheus metrics of one server: its own registry, the RPC metrics, the /metrics endpoint.

Each server has its own CollectorRegistry (never prometheus_client's global one), so several
servers in one process (the tests, an embedded completer) keep separate counts. The endpoint is
prometheus_client's HTTP server on `metrics_host:metrics_port`; it answers any path with the
text exposition format, and is stopped with the gRPC server.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import grpc
from prometheus_client import CollectorRegistry, Counter, Histogram, start_http_server

_log = logging.getLogger(__name__)

# Seconds: a health check (sub-millisecond) up to a completion at the default work budget
# (60 s) and long streams (a frame stream or a watch lasts as long as a robot's run).
LATENCY_BUCKETS_S = (
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5,
    1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0,
)  # fmt: skip


class RpcMetrics:
    """Calls by method and status code, and their duration (a stream's: until it ends)."""

    def __init__(self, registry: CollectorRegistry):
        self.requests = Counter(
            "fruitmap_rpc_requests",
            "gRPC calls served, by full method name and status code",
            ["method", "code"],
            registry=registry,
        )
        self.duration = Histogram(
            "fruitmap_rpc_duration_seconds",
            "Time from a call's start to its status (streams: the whole stream), by method",
            ["method"],
            buckets=LATENCY_BUCKETS_S,
            registry=registry,
        )

    def observe(self, method: str, code: grpc.StatusCode, duration_s: float) -> None:
        self.requests.labels(method, code.name).inc()
        self.duration.labels(method).observe(duration_s)


@dataclass
class MetricsEndpoint:
    """A running /metrics HTTP server; `port` is the bound one."""

    host: str
    port: int
    _server: object
    _thread: object

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(timeout=5)


def start_metrics_endpoint(registry: CollectorRegistry, host: str, port: int) -> MetricsEndpoint:
    """Serves `registry` over HTTP on host:port (port 0: a free one, for tests)."""
    # prometheus-client >= 0.20 returns (server, thread); the server's own port is the bound one.
    server, thread = start_http_server(port, addr=host.strip("[]"), registry=registry)
    bound = server.server_address[1]
    _log.info("metrics on http://%s:%d/metrics", host, bound)
    return MetricsEndpoint(host, bound, server, thread)
