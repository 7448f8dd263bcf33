"""Randomly corrupted CompleteRequests: every one is a typed error or a completion, never a crash.

A seeded generator (fruitmap.evaluation.request_corruptions) applies 1-3 random corruptions
(bytes, shapes, dtypes, encodings, extreme numbers, NaN and Inf, dropped or copied views,
out-of-range parameters) to a valid request. The codec must answer each with a FruitmapError
(an INVALID_ARGUMENT with a reason on the wire) or accept it; an accepted one must complete
without a numeric warning (an overflow or a NaN there means a value the codec should have
refused); and through a real server every answer must be OK or a client error, with the worker
SERVING afterwards. The fuzz drill at scale, with raw bytes too: tests/test_fuzz_drill.py.
"""

from __future__ import annotations

import contextlib
import random
import warnings

import grpc
import pytest
from completer_fixtures import SPECIES, sphere_input, train_tiny_prior
from grpc_health.v1 import health_pb2, health_pb2_grpc

from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.request_codec import input_from_request, request_from_input
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings
from fruitmap.errors import FruitmapError
from fruitmap.evaluation.request_corruptions import corrupted
from fruitmap.v1 import completer_pb2_grpc

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    return train_tiny_prior(tmp_path_factory.mktemp("prior") / "strawberry.pt")


@pytest.fixture(scope="module")
def valid_request():
    return request_from_input(sphere_input(max_iterations=3), request_id="fuzz")


def test_the_codec_answers_every_corruption_with_a_typed_error_or_an_input(valid_request):
    rng = random.Random(0)
    accepted, reasons = 0, set()
    for _ in range(1500):
        try:
            input_from_request(corrupted(rng, valid_request))
            accepted += 1
        except FruitmapError as error:
            reasons.add(error.reason)
    # The generator reaches most checks; a change that made it toothless would show here.
    assert {
        "BAD_SHAPE",
        "BAD_IMAGE",
        "BAD_INTRINSICS",
        "NOT_A_ROTATION",
        "BAD_PARAMETER",
    } <= reasons
    assert 100 < accepted < 1000


def test_accepted_corruptions_complete_without_numeric_warnings(valid_request, prior):
    from fruitmap.completer.pipeline import complete

    rng = random.Random(1)
    completed = 0
    while completed < 40:
        try:
            inp = input_from_request(corrupted(rng, valid_request))
        except FruitmapError:
            continue
        if inp.species != SPECIES:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            # A FruitmapError is an answer too (e.g. FITTING_FAILED for views that contradict
            # the points); anything else, or a warning, fails the test.
            with contextlib.suppress(FruitmapError):
                complete(inp, prior)
        completed += 1


def test_a_real_server_answers_corruptions_with_client_errors_and_stays_serving(
    valid_request, prior
):
    settings = CompleterSettings(host="127.0.0.1", port=0, max_concurrent_requests=1, grace_s=0.0)
    server, _ = build_completer_server(settings, PriorStore({SPECIES: prior}))
    channel = grpc.insecure_channel(f"127.0.0.1:{server.port}")
    stub = completer_pb2_grpc.CompleterServiceStub(channel)
    health = health_pb2_grpc.HealthStub(channel)
    client_errors = {
        grpc.StatusCode.INVALID_ARGUMENT,
        grpc.StatusCode.NOT_FOUND,
        grpc.StatusCode.FAILED_PRECONDITION,
    }
    rng = random.Random(2)
    codes = set()
    try:
        for _ in range(60):
            try:
                stub.Complete(corrupted(rng, valid_request), timeout=30)
                codes.add(grpc.StatusCode.OK)
            except grpc.RpcError as error:
                assert error.code() in client_errors, (error.code(), error.details())
                codes.add(error.code())
        assert {grpc.StatusCode.OK, grpc.StatusCode.INVALID_ARGUMENT} <= codes
        status = health.Check(health_pb2.HealthCheckRequest(service=""), timeout=5).status
        assert status == health_pb2.HealthCheckResponse.SERVING
        stub.Complete(valid_request, timeout=30)  # and it still completes a good one
    finally:
        channel.close()
        server.stop(0)
