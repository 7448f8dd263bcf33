"""A fruitmap server in its own process on this machine, for benchmarks, drills and tests.

`LocalServer("mapper", ["--data-dir", D])` runs `fruitmap serve mapper --host 127.0.0.1
--port P ...` (P free, fixed across restarts so clients can reconnect), waits for its health to
say SERVING, and can stop it gracefully (SIGTERM), kill it (SIGKILL: a crash) and start it
again on the same port.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc

from fruitmap.errors import UnavailableError


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class LocalServer:
    def __init__(
        self,
        service: str,
        args: list[str] = (),
        *,
        port: int | None = None,
        env: dict[str, str] | None = None,
        startup_timeout_s: float = 120.0,
        cpus: set[int] | None = None,
    ):
        self.service = service
        self.args = list(args)
        self.port = port or free_port()
        self.env = {**os.environ, **(env or {})}
        self.startup_timeout_s = startup_timeout_s
        self.cpus = cpus  # the CPUs the process may run on (Linux affinity); None: any
        self._process: subprocess.Popen | None = None
        self._log = Path(tempfile.mkstemp(prefix=f"fruitmap-{service}-", suffix=".log")[1])

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    @property
    def log_text(self) -> str:
        return self._log.read_text(errors="replace")

    def start(self, *, wait: bool = True) -> LocalServer:
        command = [sys.executable, "-m", "fruitmap.cli.main", "serve", self.service]
        command += ["--host", "127.0.0.1", "--port", str(self.port)]
        if "--drain-s" not in self.args:
            command += ["--drain-s", "0"]  # local servers stop at once unless asked to drain
        command += self.args
        with open(self._log, "a") as log:
            pin = None if self.cpus is None else (lambda: os.sched_setaffinity(0, self.cpus))
            self._process = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, env=self.env, preexec_fn=pin
            )
        if wait:
            self.wait_serving()
        return self

    def wait_serving(self) -> None:
        deadline = time.monotonic() + self.startup_timeout_s
        with grpc.insecure_channel(self.address) as channel:
            stub = health_pb2_grpc.HealthStub(channel)
            while time.monotonic() < deadline:
                if self._process is not None and self._process.poll() is not None:
                    raise UnavailableError(
                        f"{self.service} server exited ({self._process.returncode}):\n"
                        + self.log_text[-2000:],
                        reason="SERVER_EXITED",
                    )
                try:
                    reply = stub.Check(health_pb2.HealthCheckRequest(), timeout=1.0)
                    if reply.status == health_pb2.HealthCheckResponse.SERVING:
                        return
                except grpc.RpcError:
                    pass
                time.sleep(0.1)
        raise UnavailableError(
            f"{self.service} server on {self.address} never became SERVING", reason="NOT_SERVING"
        )

    @property
    def running(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def cpu_s(self) -> float:
        """CPU seconds (user + system) the server process has used so far (Linux)."""
        assert self._process is not None, "not started"
        fields = Path(f"/proc/{self._process.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def kill(self) -> None:
        """SIGKILL: the process dies at once, as in a crash."""
        if self.running:
            self._process.send_signal(signal.SIGKILL)
            self._process.wait()

    def stop(self, timeout_s: float = 30.0) -> int | None:
        """SIGTERM and wait (a graceful stop); the exit code."""
        if self.running:
            self._process.send_signal(signal.SIGTERM)
            try:
                self._process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        return None if self._process is None else self._process.returncode

    def __enter__(self) -> LocalServer:
        return self.start() if not self.running else self

    def __exit__(self, *exc) -> None:
        self.stop()
