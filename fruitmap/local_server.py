"""A `fruitmap serve ...` in its own process on this machine, for benchmarks, studies and tests.

`start_server` runs the server as a deployed worker runs (its own process, its own torch
threads), waits until its grpc.health.v1 service says SERVING (the completer warms up its
priors first) and returns a `LocalServer`; leaving a `with` block stops it with SIGTERM, the
graceful stop a deployment uses.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

LOOPBACK = "127.0.0.1"


def free_port(host: str = LOOPBACK) -> int:
    """A port nothing listens on at the moment."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


class ServerStartError(RuntimeError):
    """The server process exited, or did not become SERVING in time."""


def wait_serving(address: str, process: subprocess.Popen, timeout_s: float = 300.0) -> None:
    """Polls the health service at `address` until SERVING; ServerStartError if `process` exits
    first (with its stderr when it was captured) or `timeout_s` passes."""
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    deadline = time.monotonic() + timeout_s
    with grpc.insecure_channel(address) as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        while time.monotonic() < deadline:
            if process.poll() is not None:
                stderr = process.communicate()[1] if process.stderr is not None else ""
                raise ServerStartError(f"the server at {address} exited: {stderr}")
            try:
                reply = stub.Check(health_pb2.HealthCheckRequest(), timeout=1.0)
                if reply.status == health_pb2.HealthCheckResponse.SERVING:
                    return
            except grpc.RpcError:
                pass
            time.sleep(0.2)
    raise ServerStartError(f"the server at {address} did not become SERVING in {timeout_s:g} s")


@dataclass
class LocalServer:
    """A running `fruitmap serve` process and the address it serves."""

    process: subprocess.Popen
    port: int
    address: str

    def stop(self, timeout_s: float = 60.0) -> None:
        """SIGTERM (a graceful stop), then wait for the process; kill it if it hangs."""
        if self.process.poll() is None:
            self.process.terminate()
        try:
            self.process.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.communicate()

    def __enter__(self) -> LocalServer:
        return self

    def __exit__(self, *_exc) -> None:
        self.stop()


def start_server(
    service: str,
    args: Sequence[str] = (),
    *,
    port: int | None = None,
    pass_address: bool = True,
    log_level: str | None = None,
    env: Mapping[str, str] | None = None,
    capture_output: bool = False,
    timeout_s: float = 300.0,
) -> LocalServer:
    """`fruitmap [--log-level L] serve SERVICE [--host 127.0.0.1 --port P] ARGS` in a new
    process, once it is SERVING. `port` defaults to a free one; `pass_address=False` leaves host
    and port to the server's own settings (e.g. a `--config` file naming `port`). `env` is added
    to this process's environment."""
    port = free_port() if port is None else port
    command = [sys.executable, "-m", "fruitmap.cli.main"]
    if log_level is not None:
        command += ["--log-level", log_level]
    command += ["serve", service]
    if pass_address:
        command += ["--host", LOOPBACK, "--port", str(port)]
    output = subprocess.PIPE if capture_output else None
    process = subprocess.Popen(
        [*command, *args],
        stdout=output,
        stderr=output,
        text=True,
        env={**os.environ, **(env or {})},
    )
    server = LocalServer(process, port, f"{LOOPBACK}:{port}")
    try:
        wait_serving(server.address, process, timeout_s)
    except BaseException:
        if process.poll() is None:
            process.kill()
            process.communicate()
        raise
    return server
