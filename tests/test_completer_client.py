"""CompleterClient: targets for one or several workers, round_robin over real servers, and which
failures it retries."""

from __future__ import annotations

import pytest

from fruitmap.clients.completer_client import CompleterClient, channel_target
from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings
from fruitmap.errors import InvalidArgumentError, ResourceExhaustedError

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def test_channel_targets():
    assert channel_target("localhost:50051") == "localhost:50051"
    assert channel_target("dns:///completer.fruitmap:50051") == "dns:///completer.fruitmap:50051"
    assert channel_target("127.0.0.1:1,127.0.0.1:2") == "ipv4:127.0.0.1:1,127.0.0.1:2"
    assert channel_target(["localhost:7", "127.0.0.1:8"]) == "ipv4:127.0.0.1:7,127.0.0.1:8"
    with pytest.raises(InvalidArgumentError):
        channel_target("")
    with pytest.raises(InvalidArgumentError):
        channel_target("127.0.0.1:1,no-port")


def _prior(species: str):
    from fruitmap.priors.decoder import SdfDecoder
    from fruitmap.priors.prior import ShapePrior

    decoder = SdfDecoder(hidden_width=8, hidden_layers=1)
    return ShapePrior(
        species=species,
        decoder=decoder,
        latent_mean=[0.0] * 32,
        latent_cov=[[0.0] * 32] * 32,
        clamp_distance_m=0.1,
        radius_bound_m=0.08,
        architecture=decoder.architecture,
    )


def test_round_robin_spreads_calls_over_workers():
    servers = []
    try:
        for species in ("sweet_pepper", "strawberry"):
            settings = CompleterSettings(host="127.0.0.1", port=0, grace_s=0.0)
            server, _ = build_completer_server(settings, PriorStore({species: _prior(species)}))
            servers.append(server)
        targets = [f"127.0.0.1:{server.port}" for server in servers]
        with CompleterClient(targets) as client:
            answered = {client.list_priors()[0].species for _ in range(12)}
        assert answered == {"sweet_pepper", "strawberry"}
    finally:
        for server in servers:
            server.stop(0)


def test_a_message_over_the_size_limit_is_not_retried():
    """gRPC's own RESOURCE_EXHAUSTED for an oversize message has no RetryInfo: one attempt."""
    from completer_fixtures import sphere_input

    settings = CompleterSettings(host="127.0.0.1", port=0, grace_s=0.0, max_message_mib=0.5)
    server, _ = build_completer_server(settings, PriorStore({"strawberry": _prior("strawberry")}))
    try:
        with CompleterClient(f"127.0.0.1:{server.port}", max_attempts=5) as client:
            attempts = []
            send = client._stub.Complete
            client._stub.Complete = lambda *a, **k: attempts.append(1) or send(*a, **k)
            with pytest.raises(ResourceExhaustedError, match="larger than max"):
                client.complete(sphere_input(n_points=100_000))  # 1.2 MB of points
        assert len(attempts) == 1
    finally:
        server.stop(0)
