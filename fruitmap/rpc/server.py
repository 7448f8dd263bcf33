"""Lifecycle of a fruitmap gRPC server: limits, health, reflection, graceful shutdown.

Both services use this: a servicer is added by a callback, the standard grpc.health.v1 service
says NOT_SERVING until the service declares itself ready (priors loaded, checkpoints read), and
SIGTERM / SIGINT flip health to NOT_SERVING, keep serving for `drain_s` (so that a probe polling
Check sees NOT_SERVING and a load balancer takes the replica out while it still answers), and
then stop with a grace period for the calls in flight. Requests that are not valid protobuf are
INVALID_ARGUMENT (fruitmap.rpc.undecodable).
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


class FruitmapServer:
    """A started gRPC server with health and reflection; `port` is the bound port."""

    def __init__(
        self,
        options: ServerOptions,
        add_servicers: Callable[[grpc.Server], None],
        service_names: Iterable[str],
    ):
        self.options = options
        self.service_names = list(service_names)
        self._server = grpc.server(
            futures.ThreadPoolExecutor(max_workers=options.max_workers),
            interceptors=[UndecodableRequestInterceptor()],
            options=[
                ("grpc.max_receive_message_length", options.max_message_bytes),
                ("grpc.max_send_message_length", options.max_message_bytes),
                ("grpc.so_reuseport", 0),
            ],
        )
        add_servicers(self._server)
        self.health = health.HealthServicer()
        health_pb2_grpc.add_HealthServicer_to_server(self.health, self._server)
        reflection.enable_server_reflection(
            [*self.service_names, health.SERVICE_NAME, reflection.SERVICE_NAME], self._server
        )
        self._set_health(health_pb2.HealthCheckResponse.NOT_SERVING)
        self.port = self._server.add_insecure_port(f"{options.host}:{options.port}")
        if self.port == 0:
            raise OSError(f"could not bind {options.host}:{options.port}")
        self._stopped = threading.Event()
        self._before_stop: list[Callable[[], None]] = []
        self._after_stop: list[Callable[[], None]] = []

    def _set_health(self, status) -> None:
        for name in ["", *self.service_names]:
            self.health.set(name, status)

    def start(self) -> FruitmapServer:
        self._server.start()
        _log.info("listening on port %d (%s)", self.port, ", ".join(self.service_names))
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
        for callback in self._before_stop:
            callback()
        _log.info("shutting down (grace %.1f s)", grace)
        self._server.stop(grace).wait()
        for callback in self._after_stop:
            callback()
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
