"""`fruitmap serve` as a real subprocess: it becomes SERVING and stops cleanly on SIGTERM."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import grpc
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_serving(port: int, process: subprocess.Popen, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    with grpc.insecure_channel(f"127.0.0.1:{port}") as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        while time.monotonic() < deadline:
            assert process.poll() is None, process.communicate()[1]
            try:
                reply = stub.Check(health_pb2.HealthCheckRequest(), timeout=1)
                if reply.status == health_pb2.HealthCheckResponse.SERVING:
                    return
            except grpc.RpcError:
                pass
            time.sleep(0.2)
    raise AssertionError("server never became SERVING")


@pytest.mark.parametrize("service", ["mapper", "completer"])
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_server_stops_cleanly_on_signal(service, signum, tmp_path):
    port = free_port()
    config = tmp_path / "fruitmap.yaml"
    # Port from the config file, grace from the environment: both sources are exercised.
    config.write_text(f"{service}:\n  port: {port}\n  host: 127.0.0.1\n")
    env = {**os.environ, f"FRUITMAP_{service.upper()}_GRACE_S": "1"}
    process = subprocess.Popen(
        [sys.executable, "-m", "fruitmap.cli.main", "serve", service, "--config", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        wait_serving(port, process)
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, stderr
    assert "shutting down (grace 1.0 s)" in stderr
    assert "stopped" in stderr
