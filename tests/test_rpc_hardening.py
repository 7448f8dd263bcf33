"""The shared server layer against hostile input and shutdown: bytes that are not protobuf,
echoed values far too long for a status, a drain that a polling health check can see, and
health watches that a stop ends."""

from __future__ import annotations

import logging
import signal
import threading
import time

import grpc
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc

from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings, MapperSettings
from fruitmap.mapper.server import build_mapper_server
from fruitmap.rpc.local_server import LocalServer
from fruitmap.rpc.status import MAX_MESSAGE_CHARS, error_info_from
from fruitmap.v1 import completer_pb2, completer_pb2_grpc, mapper_pb2

GARBAGE = [b"\xff" * 7, b"\x0a\xff\xff\xff\xff\x0f", bytes(range(256)), b"\x08" * 3]


@pytest.fixture(scope="module")
def completer_server():
    settings = CompleterSettings(host="127.0.0.1", port=0, grace_s=0.0)
    server, _ = build_completer_server(settings, prior_store=PriorStore({}))
    yield server
    server.stop(0)


@pytest.fixture(scope="module")
def mapper_server():
    server, _ = build_mapper_server(MapperSettings(host="127.0.0.1", port=0, grace_s=0.0))
    yield server
    server.stop(0)


def _raw_unary(channel, method: str):
    return channel.unary_unary(method, request_serializer=None, response_deserializer=None)


def _assert_serving(channel) -> None:
    reply = health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(), timeout=5)
    assert reply.status == health_pb2.HealthCheckResponse.SERVING


@pytest.mark.parametrize("payload", GARBAGE)
def test_bytes_that_are_not_protobuf_are_invalid_argument(completer_server, payload):
    with grpc.insecure_channel(f"127.0.0.1:{completer_server.port}") as channel:
        call = _raw_unary(channel, "/fruitmap.v1.CompleterService/Complete")
        with pytest.raises(grpc.RpcError) as caught:
            call(payload, timeout=10)
        assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        assert error_info_from(caught.value).reason == "UNDECODABLE_REQUEST"
        _assert_serving(channel)


def test_garbage_in_a_frame_stream_ends_it_with_invalid_argument_naming_the_message(
    mapper_server,
):
    good = mapper_pb2.StreamFramesRequest(session_id="no-such-session").SerializeToString()
    with grpc.insecure_channel(f"127.0.0.1:{mapper_server.port}") as channel:
        call = channel.stream_stream(
            "/fruitmap.v1.MapperService/StreamFrames",
            request_serializer=None,
            response_deserializer=None,
        )
        with pytest.raises(grpc.RpcError) as caught:
            list(call(iter([b"\xff\xff\xff", good]), timeout=10))
        assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        assert "message 0 of the request stream" in caught.value.details()
        _assert_serving(channel)


def test_a_huge_echoed_value_still_gets_a_status_with_its_reason(completer_server):
    """A 7000-character species and a 200 000-entry parameter used to overflow gRPC's trailer
    limit (RESOURCE_EXHAUSTED without ErrorInfo): the status is clipped, the reason kept."""
    request = completer_pb2.CompleteRequest(species="x" * 7000, request_id="r" * 5000)
    with grpc.insecure_channel(f"127.0.0.1:{completer_server.port}") as channel:
        stub = completer_pb2_grpc.CompleterServiceStub(channel)
        with pytest.raises(grpc.RpcError) as caught:
            stub.Complete(request, timeout=10)
    assert caught.value.code() in (
        grpc.StatusCode.INVALID_ARGUMENT,
        grpc.StatusCode.NOT_FOUND,
        grpc.StatusCode.FAILED_PRECONDITION,
    )
    info = error_info_from(caught.value)
    assert info is not None and info.reason  # our status, not the transport's
    assert len(caught.value.details()) <= MAX_MESSAGE_CHARS + 40
    assert all(len(v) <= 240 for v in info.metadata.values())


def test_rejections_are_logged_short_and_rate_limited(completer_server, caplog):
    request = completer_pb2.CompleteRequest(species="y" * 100_000)
    channel = grpc.insecure_channel(f"127.0.0.1:{completer_server.port}")
    # The limit is per process and per second: an earlier test's rejections can fill the
    # current second, and 200 quick ones would then all be dropped. Start in a second of our own.
    time.sleep(1.1)
    with caplog.at_level(logging.INFO, logger="fruitmap.rpc.status"), channel:
        stub = completer_pb2_grpc.CompleterServiceStub(channel)
        for _ in range(200):
            with pytest.raises(grpc.RpcError):
                stub.Complete(request, timeout=10)
    lines = [r.getMessage() for r in caplog.records if r.name == "fruitmap.rpc.status"]
    assert 1 <= len(lines) < 200  # at most ten a second, the rest counted
    assert max(len(line) for line in lines) < 600


def test_on_sigterm_a_polling_health_check_sees_not_serving_before_the_server_stops():
    server = LocalServer("mapper", ["--drain-s", "2"]).start()
    try:
        statuses = []
        with grpc.insecure_channel(server.address) as channel:
            health = health_pb2_grpc.HealthStub(channel)
            server._process.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                try:
                    reply = health.Check(health_pb2.HealthCheckRequest(), timeout=1)
                    statuses.append(reply.status)
                except grpc.RpcError:
                    statuses.append("gone")
                    break
                time.sleep(0.1)
        assert health_pb2.HealthCheckResponse.NOT_SERVING in statuses
        assert statuses[-1] == "gone"  # and it did stop
        assert server._process.wait(timeout=30) == 0
    finally:
        server.stop()
    assert "draining for 2.0 s" in server.log_text


def test_stop_ends_an_open_health_watch_after_not_serving_instead_of_waiting_out_the_grace():
    grace_s = 10.0
    settings = CompleterSettings(host="127.0.0.1", port=0, grace_s=grace_s)
    server, _ = build_completer_server(settings, prior_store=PriorStore({}))
    statuses, ended = [], threading.Event()
    with grpc.insecure_channel(f"127.0.0.1:{server.port}") as channel:
        stream = health_pb2_grpc.HealthStub(channel).Watch(
            health_pb2.HealthCheckRequest(), timeout=60
        )
        statuses.append(next(stream).status)  # the stream is open and answered

        def read() -> None:
            statuses.extend(reply.status for reply in stream)  # raises if cancelled
            ended.set()

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        started = time.monotonic()
        server.stop(grace_s=grace_s)
        stop_s = time.monotonic() - started
        reader.join(timeout=grace_s)
    assert ended.is_set()  # an OK end of the stream, not a cancellation at the grace's end
    assert stop_s < grace_s / 2
    assert statuses[0] == health_pb2.HealthCheckResponse.SERVING
    assert statuses[-1] == health_pb2.HealthCheckResponse.NOT_SERVING
