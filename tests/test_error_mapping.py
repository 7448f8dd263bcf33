"""Domain errors become gRPC statuses with google.rpc ErrorInfo / RetryInfo details."""

from __future__ import annotations

import grpc
import pytest

from fruitmap import errors
from fruitmap.rpc.server import FruitmapServer, ServerOptions
from fruitmap.rpc.status import error_info_from, retry_delay_s_from, translate_errors
from fruitmap.v1 import completer_pb2, completer_pb2_grpc


class RaisingServicer(completer_pb2_grpc.CompleterServiceServicer):
    """Raises whatever error the test put in `error` from GetServerInfo."""

    error: Exception = errors.FruitmapError("unset")

    @translate_errors
    def GetServerInfo(self, request, context):
        raise self.error


@pytest.fixture
def raising():
    servicer = RaisingServicer()
    server = FruitmapServer(
        ServerOptions(host="127.0.0.1", port=0),
        lambda s: completer_pb2_grpc.add_CompleterServiceServicer_to_server(servicer, s),
        ["fruitmap.v1.CompleterService"],
    ).start()
    channel = grpc.insecure_channel(f"127.0.0.1:{server.port}")
    yield servicer, completer_pb2_grpc.CompleterServiceStub(channel)
    channel.close()
    server.stop(0)


CASES = [
    (errors.InvalidArgumentError("bad", reason="TOO_FEW_POINTS"), grpc.StatusCode.INVALID_ARGUMENT),
    (errors.NotFoundError("none", reason="UNKNOWN_SPECIES"), grpc.StatusCode.NOT_FOUND),
    (errors.FailedPreconditionError("state"), grpc.StatusCode.FAILED_PRECONDITION),
    (errors.UnavailableError("down"), grpc.StatusCode.UNAVAILABLE),
    (errors.DeadlineExceededError("late"), grpc.StatusCode.DEADLINE_EXCEEDED),
    (errors.CancelledError("gone"), grpc.StatusCode.CANCELLED),
    (errors.FittingError("no cluster"), grpc.StatusCode.FAILED_PRECONDITION),
    (RuntimeError("a bug"), grpc.StatusCode.INTERNAL),
]


@pytest.mark.parametrize(("error", "code"), CASES, ids=[type(e).__name__ for e, _ in CASES])
def test_each_error_maps_to_its_code_with_error_info(raising, error, code):
    servicer, stub = raising
    servicer.error = error
    with pytest.raises(grpc.RpcError) as raised:
        stub.GetServerInfo(completer_pb2.GetServerInfoRequest(), timeout=5)
    assert raised.value.code() == code
    info = error_info_from(raised.value)
    assert info is not None and info.domain == "fruitmap.v1"
    expected_reason = error.reason if isinstance(error, errors.FruitmapError) else "INTERNAL"
    assert info.reason == expected_reason


def test_resource_exhausted_carries_a_retry_delay(raising):
    servicer, stub = raising
    servicer.error = errors.ResourceExhaustedError("busy", retry_after_s=1.5, reason="WORKER_BUSY")
    with pytest.raises(grpc.RpcError) as raised:
        stub.GetServerInfo(completer_pb2.GetServerInfoRequest(), timeout=5)
    assert raised.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert retry_delay_s_from(raised.value) == pytest.approx(1.5)
    assert error_info_from(raised.value).reason == "WORKER_BUSY"
