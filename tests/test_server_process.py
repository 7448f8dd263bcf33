"""`fruitmap serve` as a real subprocess: it becomes SERVING and stops cleanly on SIGTERM."""

from __future__ import annotations

import signal

import pytest

from fruitmap.rpc.local_server import LocalServer


@pytest.mark.parametrize("service", ["mapper", "completer"])
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_server_stops_cleanly_on_signal(service, signum, tmp_path):
    config = tmp_path / "fruitmap.yaml"
    # A grace period in the config file and another in the environment: the environment wins.
    config.write_text(f"{service}:\n  grace_s: 5\n")
    env = {f"FRUITMAP_{service.upper()}_GRACE_S": "1"}
    server = LocalServer(service, ["--config", str(config)], env=env).start()
    try:
        server._process.send_signal(signum)  # the signal under test (LocalServer.stop: SIGTERM)
        server._process.wait(timeout=30)
    finally:
        returncode = server.stop()
    assert returncode == 0, server.log_text
    assert "shutting down (grace 1.0 s)" in server.log_text
    assert "stopped" in server.log_text
