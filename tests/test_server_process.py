"""`fruitmap serve` as a real subprocess: it becomes SERVING and stops cleanly on SIGTERM."""

from __future__ import annotations

import signal

import pytest

from fruitmap.local_server import free_port, start_server


@pytest.mark.parametrize("service", ["mapper", "completer"])
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_server_stops_cleanly_on_signal(service, signum, tmp_path):
    port = free_port()
    config = tmp_path / "fruitmap.yaml"
    # Port from the config file, grace from the environment: both sources are exercised.
    config.write_text(f"{service}:\n  port: {port}\n  host: 127.0.0.1\n")
    server = start_server(
        service,
        ["--config", str(config)],
        port=port,
        pass_address=False,
        env={f"FRUITMAP_{service.upper()}_GRACE_S": "1"},
        capture_output=True,
        timeout_s=120.0,
    )
    try:
        server.process.send_signal(signum)
        _, stderr = server.process.communicate(timeout=30)
    finally:
        if server.process.poll() is None:
            server.process.kill()
    assert server.process.returncode == 0, stderr
    assert "shutting down (grace 1.0 s)" in stderr
    assert "stopped" in stderr
