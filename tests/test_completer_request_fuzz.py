"""Randomly corrupted CompleteRequests: every one is a typed error or a completion, never a crash.

A seeded generator applies 1-3 random corruptions (bytes, shapes, dtypes, encodings, extreme
numbers, NaN and Inf, dropped or copied views, out-of-range parameters) to a valid request. The
codec must answer each with a FruitmapError (an INVALID_ARGUMENT with a reason on the wire) or
accept it; an accepted one must complete without a numeric warning (an overflow or a NaN there
means a value the codec should have refused); and through a real server every answer must be
OK or a client error, with the worker SERVING afterwards.
"""

from __future__ import annotations

import contextlib
import random
import warnings

import grpc
import numpy as np
import pytest
from completer_fixtures import SPECIES, sphere_input, train_tiny_prior
from grpc_health.v1 import health_pb2, health_pb2_grpc

from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.request_codec import input_from_request, request_from_input
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings
from fruitmap.errors import FruitmapError
from fruitmap.rpc import arrays
from fruitmap.v1 import common_pb2, completer_pb2, completer_pb2_grpc

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

EXTREME_FLOATS = [0.0, -1.0, 1e-300, 1e300, float("nan"), float("inf"), -float("inf"), 3.0, 2e6]
EXTREME_INTS = [0, 1, 2, 3, 7, -1, 100_000, 2**31, 2**62, -(2**62)]


def _corrupt_array(rng: random.Random, array: common_pb2.NDArray) -> None:
    choice = rng.randrange(4)
    if choice == 0:
        array.dtype = rng.randrange(8)
    elif choice == 1:
        del array.shape[:]
        array.shape.extend(rng.choice(EXTREME_INTS) for _ in range(rng.randrange(5)))
    elif choice == 2:
        array.data = array.data[: rng.randrange(len(array.data) + 1)]
    else:
        data = bytearray(array.data)
        for _ in range(5):
            if data:
                data[rng.randrange(len(data))] = rng.randrange(256)
        array.data = bytes(data)


def _corrupt_image(rng: random.Random, image: common_pb2.Image) -> None:
    choice = rng.randrange(4)
    if choice == 0:
        image.encoding = rng.randrange(5)
    elif choice == 1:
        encoded = bytearray(image.encoded)
        for _ in range(rng.randrange(1, 20)):
            if encoded:
                encoded[rng.randrange(len(encoded))] = rng.randrange(256)
        image.encoded = bytes(encoded)
    elif choice == 2:
        image.encoded = image.encoded[: rng.randrange(len(image.encoded) + 1)]
    else:
        shape = [rng.choice([0, 1, 63, 64]) for _ in range(rng.randrange(1, 4))]
        dtype = rng.choice([np.uint8, np.uint16, np.float32, np.float64, np.int32])
        image.encoding = common_pb2.IMAGE_ENCODING_RAW
        image.raw.CopyFrom(arrays.ndarray_to_proto(np.zeros(shape, dtype)))
        if rng.random() < 0.5:
            _corrupt_array(rng, image.raw)


def _corrupt_view(rng: random.Random, view: completer_pb2.View) -> None:
    choice = rng.randrange(5)
    if choice == 0:
        _corrupt_image(rng, view.depth if rng.random() < 0.5 else view.mask)
    elif choice == 1:
        setattr(view.intrinsics, rng.choice(["fx", "fy", "cx", "cy"]), rng.choice(EXTREME_FLOATS))
    elif choice == 2:
        setattr(view.intrinsics, rng.choice(["width", "height"]), rng.choice([0, 1, 63, 65, 2**31]))
    elif choice == 3:
        matrix = list(view.t_world_camera.matrix)
        if rng.random() < 0.2:
            matrix = matrix[: rng.randrange(16)]
        elif matrix:
            matrix[rng.randrange(len(matrix))] = rng.choice(EXTREME_FLOATS)
        del view.t_world_camera.matrix[:]
        view.t_world_camera.matrix.extend(matrix)
    else:
        view.depth_scale = rng.choice(EXTREME_FLOATS)
        view.instance_id = rng.choice([0, 1, 255, 256, 2**32 - 1])


def _corrupt_parameter(rng: random.Random, parameters: completer_pb2.CompletionParameters) -> None:
    field = rng.choice(parameters.DESCRIPTOR.fields)
    if field.type == field.TYPE_DOUBLE:
        setattr(parameters, field.name, rng.choice(EXTREME_FLOATS))
    elif field.type == field.TYPE_BOOL:
        setattr(parameters, field.name, rng.random() < 0.5)
    else:
        setattr(parameters, field.name, rng.choice([0, 1, 2, 5, 64, 65, 1000, 100_000, 2**32 - 1]))


def corrupted(rng: random.Random, valid: completer_pb2.CompleteRequest):
    """A copy of `valid` with 1-3 random corruptions."""
    request = completer_pb2.CompleteRequest()
    request.CopyFrom(valid)
    for _ in range(rng.randrange(1, 4)):
        choice = rng.randrange(6)
        if choice == 0:
            _corrupt_array(rng, request.points)
        elif choice in (1, 2) and request.views:
            _corrupt_view(rng, rng.choice(request.views))
        elif choice == 3:
            _corrupt_parameter(rng, request.parameters)
        elif choice == 4:
            request.species = rng.choice(["", " ", SPECIES, "STRAWBERRY", "x" * 1000, "a\x00b"])
        elif request.views and rng.random() < 0.5:
            del request.views[rng.randrange(len(request.views))]
        elif request.views:
            request.views.add().CopyFrom(rng.choice(request.views))
    return request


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
