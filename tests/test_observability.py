"""Metrics and logs of real servers: /metrics scraped over HTTP after a few calls, request ids
echoed in the initial metadata and written in JSON log lines, hostile request ids clipped."""

from __future__ import annotations

import io
import json
import logging
import socket
import sys
import threading
import time
import urllib.error
import urllib.request

import grpc
import numpy as np
import pytest
from completer_fixtures import SPECIES, sphere_input, train_tiny_prior
from mapper_scenes import Ball, camera_at, render
from prometheus_client.parser import text_string_to_metric_families

from fruitmap.cli.main import build_parser
from fruitmap.cli.serve import _flags
from fruitmap.clients.completer_client import CompleterClient
from fruitmap.clients.mapper_client import MapperClient
from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.request_codec import request_from_input
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings, MapperSettings, load_settings
from fruitmap.errors import FailedPreconditionError, UnavailableError
from fruitmap.log_format import JsonFormatter, make_handler
from fruitmap.mapper.frame_codec import frame_to_proto
from fruitmap.mapper.server import build_mapper_server
from fruitmap.rpc import request_id
from fruitmap.rpc.arrays import intrinsics_to_proto
from fruitmap.rpc.retry import RetryStats
from fruitmap.v1 import completer_pb2, completer_pb2_grpc, mapper_pb2, mapper_pb2_grpc

SERVICE = "/fruitmap.v1.CompleterService"


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def scrape(port: int) -> dict[tuple[str, frozenset], float]:
    """Every sample of http://127.0.0.1:port/metrics: (name, labels) -> value."""
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5) as reply:
        text = reply.read().decode()
    return {
        (sample.name, frozenset(sample.labels.items())): sample.value
        for family in text_string_to_metric_families(text)
        for sample in family.samples
    }


def value(samples, name: str, **labels) -> float:
    return samples.get((name, frozenset(labels.items())), 0.0)


def wait_until(predicate, timeout_s: float = 20.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


# ---------------------------------------------------------------- completer


@pytest.fixture(scope="module")
def completer(tmp_path_factory):
    """(server, servicer, metrics port) of a one-slot worker with the tiny prior."""
    prior = train_tiny_prior(tmp_path_factory.mktemp("prior") / "strawberry.pt")
    port = free_port()
    settings = CompleterSettings(
        host="127.0.0.1", port=0, grace_s=0.0, max_concurrent_requests=1, metrics_port=port
    )
    server, servicer = build_completer_server(settings, PriorStore({SPECIES: prior}))
    yield server, servicer, port
    server.stop(0)


@pytest.fixture
def stub(completer):
    with grpc.insecure_channel(f"127.0.0.1:{completer[0].port}") as channel:
        yield completer_pb2_grpc.CompleterServiceStub(channel)


def test_calls_are_counted_by_method_and_code(completer, stub):
    server, _, port = completer
    before = scrape(port)
    with CompleterClient(f"127.0.0.1:{server.port}") as client:
        client.list_priors()
        client.list_priors()
        client.server_info()
    with pytest.raises(grpc.RpcError) as caught:
        stub.Complete(completer_pb2.CompleteRequest(species=SPECIES), timeout=10)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    after = scrape(port)

    def moved(method: str, code: str) -> float:
        name = "fruitmap_rpc_requests_total"
        labels = {"method": f"{SERVICE}/{method}", "code": code}
        return value(after, name, **labels) - value(before, name, **labels)

    assert moved("ListPriors", "OK") == 2
    assert moved("GetServerInfo", "OK") == 1
    assert moved("Complete", "INVALID_ARGUMENT") == 1
    count = "fruitmap_rpc_duration_seconds_count"
    method = {"method": f"{SERVICE}/ListPriors"}
    assert value(after, count, **method) - value(before, count, **method) == 2


def test_undecodable_and_unknown_methods_are_counted_without_a_label_per_name(completer):
    server, _, port = completer
    with grpc.insecure_channel(f"127.0.0.1:{server.port}") as channel:
        raw = channel.unary_unary(f"{SERVICE}/Complete")
        with pytest.raises(grpc.RpcError) as caught:
            raw(b"\xff" * 7, timeout=10)
        assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        with pytest.raises(grpc.RpcError) as caught:
            channel.unary_unary(f"{SERVICE}/NoSuchMethod-x1")(b"", timeout=10)
        assert caught.value.code() == grpc.StatusCode.UNIMPLEMENTED
    samples = scrape(port)
    complete = {"method": f"{SERVICE}/Complete", "code": "INVALID_ARGUMENT"}
    assert value(samples, "fruitmap_rpc_requests_total", **complete) >= 1
    methods = {dict(labels).get("method") for _, labels in samples}
    assert not any("NoSuchMethod" in (m or "") for m in methods)


def test_a_completion_past_its_deadline_ends_quietly(completer, caplog, monkeypatch):
    """The client's deadline passes mid-fit: the worker stops at its next check and the call
    ends DEADLINE_EXCEEDED, without an error line or a traceback in the server's log."""
    server, servicer, _ = completer

    def a_fit_that_only_checks(complete_fn, inp, prior, stop_check):
        while True:  # as the LM loop between iterations, on any machine's speed
            stop_check()
            time.sleep(0.01)

    monkeypatch.setattr(servicer, "run_completion", a_fit_that_only_checks)
    request = request_from_input(sphere_input())
    with (
        caplog.at_level(logging.INFO),
        grpc.insecure_channel(f"127.0.0.1:{server.port}") as channel,
    ):
        stub = completer_pb2_grpc.CompleterServiceStub(channel)
        with pytest.raises(grpc.RpcError) as caught:
            stub.Complete(request, timeout=0.3)
        assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
        # the slot comes back once the fit has stopped: the worker answers the next call
        assert wait_until(lambda: server_info_active(stub) == 0)
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]


def server_info_active(stub) -> int:
    return stub.GetServerInfo(completer_pb2.GetServerInfoRequest(), timeout=5).active_requests


def test_a_completion_fills_the_phase_histograms(completer):
    server, _, port = completer
    before = scrape(port)
    with CompleterClient(f"127.0.0.1:{server.port}") as client:
        client.complete(sphere_input())
    after = scrape(port)
    for phase in ("initialise", "optimise", "mesh"):
        name = "fruitmap_completion_phase_seconds_count"
        assert value(after, name, phase=phase) - value(before, name, phase=phase) == 1
    assert value(after, "fruitmap_completions_in_flight") == 0
    ok = {"method": f"{SERVICE}/Complete", "code": "OK"}
    name = "fruitmap_rpc_requests_total"
    assert value(after, name, **ok) - value(before, name, **ok) == 1


def test_a_busy_refusal_is_counted_and_the_slot_shows_in_flight(completer, stub):
    _, servicer, port = completer
    before = scrape(port)
    token = servicer._acquire_slot("holder")  # the worker's one slot, taken
    try:
        assert value(scrape(port), "fruitmap_completions_in_flight") == 1
        request = completer_pb2.CompleteRequest(species=SPECIES, request_id="refused")
        with pytest.raises(grpc.RpcError) as caught:
            stub.Complete(request, timeout=10)
        assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        during = scrape(port)
        assert value(during, "fruitmap_completion_callers_waiting") == 1
    finally:
        servicer._release_slot(token)
    after = scrape(port)
    rejected = "fruitmap_completions_rejected_busy_total"
    assert value(after, rejected) - value(before, rejected) == 1
    assert value(after, "fruitmap_completions_in_flight") == 0


# ---------------------------------------------------------------- request ids


def _echoed(stub, metadata=()) -> str:
    _, call = stub.GetServerInfo.with_call(
        completer_pb2.GetServerInfoRequest(), metadata=metadata, timeout=10
    )
    return dict(call.initial_metadata())[request_id.METADATA_KEY]


def test_the_request_id_sent_comes_back_in_the_initial_metadata(stub):
    assert _echoed(stub, request_id.metadata("robot-7.call-42")) == "robot-7.call-42"
    generated = _echoed(stub)  # none sent: the server makes one
    assert len(generated) == 32 and int(generated, 16) >= 0


def test_a_hostile_request_id_is_clipped_to_printable_ascii(stub):
    echoed = _echoed(stub, ((request_id.METADATA_KEY, "a" * 5000),))  # sent as it is
    assert echoed == "a" * request_id.MAX_CHARS
    assert request_id.clean("ab\x00c\td é\x7f") == "abcd"
    assert len(request_id.clean("\x01\x02")) == 32  # nothing printable left: a new id


def test_a_caller_s_request_id_that_grpc_metadata_cannot_carry_is_cleaned_first(completer):
    server, _, _ = completer
    with CompleterClient(f"127.0.0.1:{server.port}") as client:
        # "é" is no metadata character: sent raw, gRPC would fail the call before it left
        response = client.complete_response(sphere_input(), request_id="tüte-7\n")
    assert response.request_id == "tüte-7\n"  # the proto field keeps the caller's own id
    assert request_id.metadata("tüte-7\n") == ((request_id.METADATA_KEY, "tte-7"),)


def test_a_failed_call_echoes_its_request_id_too(stub):
    metadata = request_id.metadata("bad-one")
    call = stub.Complete.future(completer_pb2.CompleteRequest(), metadata=metadata, timeout=10)
    with pytest.raises(grpc.RpcError):
        call.result()
    assert dict(call.initial_metadata())[request_id.METADATA_KEY] == "bad-one"


def test_a_completion_thread_knows_the_request_id_of_its_call(completer):
    _, servicer, _ = completer

    def seen(device):  # stands for the completion function (run_completion adds `device`)
        return request_id.current()

    scope = request_id.context_with("from-the-handler")
    assert scope.run(servicer.run_completion, seen) == "from-the-handler"
    assert servicer.run_completion(seen) is None


def test_a_rejection_log_line_is_json_with_the_request_id(stub):
    stream = io.StringIO()
    handler = make_handler("json", stream)
    logger = logging.getLogger("fruitmap.rpc.status")
    old_level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        # The rejection log writes ten lines a second at most: a busy second drops ours.
        for attempt in range(3):
            rid = f"json-log-{attempt}"
            request = completer_pb2.CompleteRequest(species="no-such-species-" * 3)
            with pytest.raises(grpc.RpcError):
                stub.Complete(request, metadata=request_id.metadata(rid), timeout=10)
            if rid in stream.getvalue():
                break
            time.sleep(1.1)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
    entries = [json.loads(line) for line in stream.getvalue().splitlines()]
    mine = [e for e in entries if e.get("request_id") == rid]
    assert mine, entries
    assert mine[0]["level"] == "INFO" and mine[0]["logger"] == "fruitmap.rpc.status"
    assert "Complete" in mine[0]["message"]


def test_json_lines_are_one_valid_object_each():
    formatter = JsonFormatter()
    record = logging.LogRecord("x.y", logging.ERROR, __file__, 1, 'two\nlines "quoted"', (), None)
    try:
        raise ValueError("boom")
    except ValueError:
        failing = logging.LogRecord("x.y", logging.ERROR, __file__, 2, "failed", (), sys.exc_info())
    lines = [formatter.format(record), formatter.format(failing)]
    assert all("\n" not in line for line in lines)
    first, second = (json.loads(line) for line in lines)
    assert first["message"] == 'two\nlines "quoted"' and first["level"] == "ERROR"
    assert first["logger"] == "x.y" and first["time"].endswith("+00:00")
    assert "request_id" not in first  # written outside any request
    assert "ValueError: boom" in second["exception"]
    scoped = request_id.context_with("in-a-call").run(formatter.format, record)
    assert json.loads(scoped)["request_id"] == "in-a-call"


def test_the_flags_reach_the_settings(monkeypatch):
    args = build_parser().parse_args(
        ["serve", "mapper", "--metrics-port", "9102", "--log-format", "json"]
    )
    flags = _flags(args, ())
    settings = load_settings(MapperSettings, None, **flags)
    assert (settings.metrics_port, settings.metrics_host, settings.log_format) == (9102, "", "json")
    monkeypatch.setenv("FRUITMAP_COMPLETER_METRICS_PORT", "9101")
    assert load_settings(CompleterSettings).metrics_port == 9101
    with pytest.raises(SystemExit):
        build_parser().parse_args(["serve", "completer", "--log-format", "xml"])


# ---------------------------------------------------------------- mapper

BALLS = [Ball((0.0, 0.0, 1.0), 0.04), Ball((0.2, 0.0, 1.0), 0.035)]


def test_a_stream_the_client_cancels_counts_as_cancelled():
    port = free_port()
    settings = MapperSettings(
        host="127.0.0.1", port=0, grace_s=0.0, metrics_port=port, completers=["none"]
    )
    server, _ = build_mapper_server(settings)
    method = {"method": "/fruitmap.v1.MapperService/WatchFruits", "code": "CANCELLED"}
    try:
        with grpc.insecure_channel(f"127.0.0.1:{server.port}") as channel:
            stub = mapper_pb2_grpc.MapperServiceStub(channel)
            stub.CreateSession(mapper_pb2.CreateSessionRequest(session_id="w"), timeout=5)
            watch = stub.WatchFruits(mapper_pb2.WatchFruitsRequest(session_id="w"), timeout=30)
            time.sleep(0.3)
            watch.cancel()
            assert wait_until(
                lambda: value(scrape(port), "fruitmap_rpc_requests_total", **method) == 1
            )
    finally:
        server.stop(0)


def test_a_frame_stream_the_client_cancels_counts_as_cancelled_and_logs_no_error(caplog):
    port = free_port()
    settings = MapperSettings(
        host="127.0.0.1", port=0, grace_s=0.0, metrics_port=port, completers=["none"]
    )
    server, _ = build_mapper_server(settings)
    method = {"method": "/fruitmap.v1.MapperService/StreamFrames", "code": "CANCELLED"}
    never = threading.Event()

    def requests():
        never.wait(30)  # the robot sends nothing more: the stream is open, then cancelled
        yield from ()

    try:
        with (
            caplog.at_level(logging.INFO),
            grpc.insecure_channel(f"127.0.0.1:{server.port}") as channel,
        ):
            stub = mapper_pb2_grpc.MapperServiceStub(channel)
            stub.CreateSession(mapper_pb2.CreateSessionRequest(session_id="s"), timeout=5)
            stream = stub.StreamFrames(requests(), timeout=30)
            time.sleep(0.3)
            stream.cancel()
            assert wait_until(
                lambda: value(scrape(port), "fruitmap_rpc_requests_total", **method) == 1
            )
            internal = {"method": method["method"], "code": "INTERNAL"}
            assert value(scrape(port), "fruitmap_rpc_requests_total", **internal) == 0
    finally:
        never.set()
        server.stop(0)
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]


class ScriptedCompleter:
    """Unreachable once (a requeue), then holds each completion until `release` is set and
    fails it for good; reports client retries like a RemoteCompleter."""

    def __init__(self):
        self.calls = 0
        self.running = threading.Event()
        self.release = threading.Event()
        self.retry_stats = RetryStats(calls=3, retries_busy=2, retries_unavailable=1)
        self._lock = threading.Lock()

    def complete(self, inp):
        with self._lock:
            self.calls += 1
            first = self.calls == 1
        if first:
            raise UnavailableError("no worker yet", reason="TEST_UNREACHABLE")
        self.running.set()
        self.release.wait(30)
        raise FailedPreconditionError("scripted failure", reason="TEST_DONE")

    def close(self):
        self.release.set()


def test_mapper_metrics_follow_frames_sessions_and_the_completion_queue():
    completer = ScriptedCompleter()
    port = free_port()
    # One completion worker: the queue's order (and so each count below) is deterministic.
    settings = MapperSettings(
        host="127.0.0.1", port=0, grace_s=0.0, metrics_port=port, completion_workers=1
    )
    server, _ = build_mapper_server(settings, completer=completer)
    try:
        frames = [
            frame_to_proto(render(BALLS, camera_at(x), i)[0])
            for i, x in enumerate(np.linspace(-0.05, 0.05, 6))
        ]
        first = render(BALLS, camera_at(0.0), 0)[0]
        intrinsics = intrinsics_to_proto(first.K, first.depth_m.shape[1], first.depth_m.shape[0])
        with MapperClient(f"127.0.0.1:{server.port}") as client:
            client.create_session(session_id="s1", robot_id="r", intrinsics=intrinsics)
            summary = client.stream_frames("s1", lambda after: iter(frames + frames[-1:]))
            assert (summary.integrated, summary.duplicates) == (6, 1)
            samples = scrape(port)
            assert value(samples, "fruitmap_frames_total", status="integrated") == 6
            assert value(samples, "fruitmap_frames_total", status="duplicate") == 1
            assert value(samples, "fruitmap_frames_total", status="rejected") == 0
            assert value(samples, "fruitmap_frame_integrate_seconds_count") == 7
            assert value(samples, "fruitmap_sessions", state="open") == 1
            stream = {"method": "/fruitmap.v1.MapperService/StreamFrames", "code": "OK"}
            assert value(samples, "fruitmap_rpc_requests_total", **stream) == 1

            session = client.close_session("s1", wait_for_completion=False)
            assert session.fruits_total >= 1
            assert completer.running.wait(20), "no completion started"
            samples = scrape(port)
            assert value(samples, "fruitmap_sessions", state="closing") == 1
            assert value(samples, "fruitmap_completions_in_flight") == 1
            assert value(samples, "fruitmap_completion_requeues_total") == 1
            assert value(samples, "fruitmap_completion_queue_length") == session.fruits_total - 1
            assert value(samples, "fruitmap_completer_retries_total", reason="busy") == 2
            assert value(samples, "fruitmap_completer_retries_total", reason="unavailable") == 1

            completer.release.set()
            assert wait_until(lambda: client.get_session("s1").fruits_pending == 0)
            assert wait_until(
                lambda: (
                    value(scrape(port), "fruitmap_completions_in_flight") == 0
                    and value(scrape(port), "fruitmap_completion_queue_length") == 0
                )
            )
    finally:
        completer.release.set()
        server.stop(0)
    with pytest.raises(urllib.error.URLError):  # the endpoint stops with the server
        scrape(port)
