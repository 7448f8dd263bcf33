"""Lifecycle of a fruitmap gRPC server: limits, health, reflection, graceful shutdown.

Both services use this: a servicer is added by a callback, the standard grpc.health.v1 service
says NOT_SERVING until the service declares itself ready (priors loaded, checkpoints read), and
SIGTERM / SIGINT flip health to NOT_SERVING, keep serving for `drain_s` (so that a probe polling
Check sees NOT_SERVING and a load balancer takes the replica out while it still answers), and
then stop with a grace period for the calls in flight. Requests that are not valid protobuf are
INVALID_ARGUMENT (fruitmap.rpc.undecodable). TLS, bearer tokens and a per-peer call limit are
options (fruitmap.rpc.server_security builds them from settings; docs/operations.md).
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable, Iterable
from concurrent import futures
from dataclasses import dataclass

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection
from prometheus_client import CollectorRegistry

from fruitmap import errors
from fruitmap.rpc.auth import BearerTokenInterceptor
from fruitmap.rpc.ending_health import EndingHealthServicer
from fruitmap.rpc.metrics import RpcMetrics, start_metrics_endpoint
from fruitmap.rpc.observing import ObservingInterceptor, full_method_names
from fruitmap.rpc.peer_limit import PeerLimitInterceptor
from fruitmap.rpc.tls import ServerTls
from fruitmap.rpc.tokens import TokenSet
from fruitmap.rpc.undecodable import UndecodableRequestInterceptor

_log = logging.getLogger(__name__)

MiB = 1024 * 1024


@dataclass
class ServerOptions:
    """Transport settings common to both servers."""

    host: str = "127.0.0.1"
    port: int = 0
    max_message_bytes: int = 64 * MiB
    max_workers: int = 8
    grace_s: float = 10.0
    # NOT_SERVING this long before the server stops taking calls (0: stop at once).
    drain_s: float = 0.0
    # The Prometheus /metrics endpoint: None = none; 0 = a free port (tests). metrics_host
    # None = `host`.
    metrics_port: int | None = None
    metrics_host: str | None = None
    # Security (fruitmap.rpc.server_security builds these from settings): None = plaintext,
    # None = no token needed, 0 = no per-peer limit.
    tls: ServerTls | None = None
    tokens: TokenSet | None = None
    max_calls_per_peer: int = 0

    def security_summary(self) -> str:
        """A log line's account of the transport (names files and counts, no secret)."""
        if self.tls is None:
            transport = "plaintext"
        else:
            transport = "mutual TLS" if self.tls.mutual else "TLS"
            transport += f" (certificate {self.tls.cert_file})"
        tokens = f"{len(self.tokens)} bearer tokens accepted" if self.tokens else "no token needed"
        limit = self.max_calls_per_peer or "no"
        return f"{transport}; {tokens}; {limit} calls at once per peer"


def _security_interceptors(options: ServerOptions) -> list[grpc.ServerInterceptor]:
    """The token check first (an unknown caller is not counted), then the per-peer limit."""
    interceptors = []
    if options.tokens is not None:
        interceptors.append(BearerTokenInterceptor(options.tokens))
    if options.max_calls_per_peer:
        interceptors.append(PeerLimitInterceptor(options.max_calls_per_peer))
    return interceptors


class FruitmapServer:
    """A started gRPC server with health and reflection; `port` is the bound port."""

    def __init__(
        self,
        options: ServerOptions,
        add_servicers: Callable[[grpc.Server], None],
        service_names: Iterable[str],
        metrics_registry: CollectorRegistry | None = None,
    ):
        self.options = options
        self.service_names = list(service_names)
        # This server's metrics (the service's own, registered by its builder, and the RPCs').
        self.metrics_registry = (
            metrics_registry if metrics_registry is not None else CollectorRegistry()
        )
        self.rpc_metrics = RpcMetrics(self.metrics_registry)
        self.metrics_endpoint = None
        self._server = grpc.server(
            futures.ThreadPoolExecutor(max_workers=options.max_workers),
            # Observing first: it wraps the others, so their refusals are counted and logged
            # with the request id too.
            interceptors=[
                ObservingInterceptor(self.rpc_metrics, self._method_names()),
                *_security_interceptors(options),
                UndecodableRequestInterceptor(),
            ],
            options=[
                ("grpc.max_receive_message_length", options.max_message_bytes),
                ("grpc.max_send_message_length", options.max_message_bytes),
                ("grpc.so_reuseport", 0),
            ],
        )
        add_servicers(self._server)
        # A quarter of the handler threads at most for open health Watches (each holds one).
        self.health = EndingHealthServicer(max_watches=max(1, options.max_workers // 4))
        health_pb2_grpc.add_HealthServicer_to_server(self.health, self._server)
        reflection.enable_server_reflection(
            [*self.service_names, health.SERVICE_NAME, reflection.SERVICE_NAME], self._server
        )
        self._set_health(health_pb2.HealthCheckResponse.NOT_SERVING)
        address = f"{options.host}:{options.port}"
        if options.tls is not None:
            credentials = options.tls.credentials()  # unreadable or non-PEM files: BAD_TLS_FILE
            try:
                self.port = self._server.add_secure_port(address, credentials)
            except RuntimeError:
                # gRPC says only "Failed to bind": a key that is not the certificate's is the
                # usual cause, a taken port the other.
                raise errors.InvalidArgumentError(
                    f"could not serve TLS on {address} with certificate {options.tls.cert_file}"
                    f" and key {options.tls.key_file}: the key must be the certificate's (or "
                    "the port is taken)",
                    reason="BAD_TLS_FILE",
                ) from None
        else:
            self.port = self._server.add_insecure_port(address)
        if self.port == 0:
            raise OSError(f"could not bind {options.host}:{options.port}")
        self._stopped = threading.Event()
        self._before_stop: list[Callable[[], None]] = []
        self._after_stop: list[Callable[[], None]] = []

    def _method_names(self) -> set[str]:
        return full_method_names(
            [*self.service_names, health.SERVICE_NAME, reflection.SERVICE_NAME]
        )

    def _set_health(self, status) -> None:
        for name in ["", *self.service_names]:
            self.health.set(name, status)

    def start(self) -> FruitmapServer:
        if self.options.metrics_port is not None:
            # Before gRPC: a metrics port that cannot be bound fails the start, not later.
            host = self.options.metrics_host or self.options.host
            self.metrics_endpoint = start_metrics_endpoint(
                self.metrics_registry, host, self.options.metrics_port
            )
        self._server.start()
        _log.info("listening on port %d (%s)", self.port, ", ".join(self.service_names))
        _log.info("security: %s", self.options.security_summary())
        return self

    def set_serving(self) -> None:
        """Declares the server ready: health answers SERVING from now on."""
        self._set_health(health_pb2.HealthCheckResponse.SERVING)
        _log.info("health: SERVING")

    def on_stop(
        self,
        before: Callable[[], None] | None = None,
        after: Callable[[], None] | None = None,
    ) -> None:
        """Callbacks of `stop`: `before` once health says NOT_SERVING (end the streams that
        would hold the grace period: watches), `after` once the last call is done (write
        state)."""
        if before is not None:
            self._before_stop.append(before)
        if after is not None:
            self._after_stop.append(after)

    def stop(self, grace_s: float | None = None, drain_s: float = 0.0) -> None:
        """NOT_SERVING first; calls still served for drain_s (a signal drains for the
        configured `drain_s`); then streams that would hold the grace period (watches) are
        ended, no call is accepted, and running ones get grace_s."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        grace = self.options.grace_s if grace_s is None else grace_s
        drain = drain_s
        self.health.enter_graceful_shutdown()
        if drain > 0:
            _log.info("health: NOT_SERVING; draining for %.1f s", drain)
            time.sleep(drain)
        # Health watches have seen NOT_SERVING; open, they would hold the whole grace period.
        self.health.end_watches()
        for callback in self._before_stop:
            callback()
        _log.info("shutting down (grace %.1f s)", grace)
        self._server.stop(grace).wait()
        for callback in self._after_stop:
            callback()
        if self.metrics_endpoint is not None:
            self.metrics_endpoint.close()
        _log.info("stopped")

    def wait_for_termination(self) -> None:
        self._server.wait_for_termination()

    def run_until_signal(self) -> None:
        """Blocks until SIGTERM or SIGINT, then stops gracefully."""
        received = threading.Event()

        def handle(signum, _frame):
            _log.info("received %s", signal.Signals(signum).name)
            received.set()

        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, handle)
        while not received.wait(0.5):
            pass
        self.stop(drain_s=self.options.drain_s)
