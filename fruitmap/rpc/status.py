"""The one place where domain errors become gRPC statuses.

Each FruitmapError subclass maps to one status code; the status carries google.rpc details: an
ErrorInfo (reason, domain, metadata) that a client can switch on, and a RetryInfo when the server
knows when a retry can succeed (a full worker).
"""

from __future__ import annotations

import functools
import inspect
import logging
import threading
import time

import grpc
from google.protobuf import duration_pb2
from google.rpc import code_pb2, error_details_pb2, status_pb2
from grpc_status import rpc_status

from fruitmap import errors
from fruitmap.rpc import request_id

ERROR_DOMAIN = "fruitmap.v1"

_log = logging.getLogger(__name__)

# Bounds on what a status echoes of a request: gRPC fails a call whose trailers pass 16 KiB
# (without our ErrorInfo), and a log line per request must stay short.
MAX_MESSAGE_CHARS = 500
MAX_METADATA_CHARS = 200
MAX_METADATA_ENTRIES = 16
MAX_LOG_CHARS = 200
MAX_METHOD_CHARS = 100  # a method name is the client's choice too


def clip(text: str, limit: int) -> str:
    """`text` cut to `limit` characters, saying how much was cut."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text) - limit} more characters)"


# Most specific first: isinstance() picks the first match.
STATUS_BY_ERROR: list[tuple[type[errors.FruitmapError], grpc.StatusCode]] = [
    (errors.InvalidArgumentError, grpc.StatusCode.INVALID_ARGUMENT),
    (errors.NotFoundError, grpc.StatusCode.NOT_FOUND),
    (errors.AlreadyExistsError, grpc.StatusCode.ALREADY_EXISTS),
    (errors.FailedPreconditionError, grpc.StatusCode.FAILED_PRECONDITION),
    (errors.ResourceExhaustedError, grpc.StatusCode.RESOURCE_EXHAUSTED),
    (errors.UnavailableError, grpc.StatusCode.UNAVAILABLE),
    (errors.UnauthenticatedError, grpc.StatusCode.UNAUTHENTICATED),
    (errors.DeadlineExceededError, grpc.StatusCode.DEADLINE_EXCEEDED),
    (errors.CancelledError, grpc.StatusCode.CANCELLED),
    # A fit that cannot produce a result is a property of the data sent, not a server fault.
    (errors.FittingError, grpc.StatusCode.FAILED_PRECONDITION),
]


def status_code_for(error: errors.FruitmapError) -> grpc.StatusCode:
    for error_type, code in STATUS_BY_ERROR:
        if isinstance(error, error_type):
            return code
    return grpc.StatusCode.INTERNAL


def to_rpc_status(error: errors.FruitmapError) -> grpc.Status:
    """A grpc.Status with the code, message and google.rpc details of `error`."""
    code = status_code_for(error)
    metadata = {
        clip(key, 64): clip(value, MAX_METADATA_CHARS)
        for key, value in list(error.metadata.items())[:MAX_METADATA_ENTRIES]
    }
    info = error_details_pb2.ErrorInfo(
        reason=clip(error.reason, 64), domain=ERROR_DOMAIN, metadata=metadata
    )
    message = clip(error.message, MAX_MESSAGE_CHARS)
    status = status_pb2.Status(code=getattr(code_pb2, code.name), message=message)
    status.details.add().Pack(info)
    retry_after_s = getattr(error, "retry_after_s", None)
    if retry_after_s is not None:
        delay = duration_pb2.Duration()
        delay.FromNanoseconds(int(retry_after_s * 1e9))
        status.details.add().Pack(error_details_pb2.RetryInfo(retry_delay=delay))
    return rpc_status.to_status(status)


def _detail(rpc_error: grpc.RpcError, message_type):
    """The first detail of type `message_type` in a failed call's status, or None."""
    status = rpc_status.from_call(rpc_error)
    for detail in status.details if status is not None else []:
        if detail.Is(message_type.DESCRIPTOR):
            message = message_type()
            detail.Unpack(message)
            return message
    return None


def error_info_from(rpc_error: grpc.RpcError) -> error_details_pb2.ErrorInfo | None:
    """The ErrorInfo detail of a failed call (client side), if the server sent one."""
    return _detail(rpc_error, error_details_pb2.ErrorInfo)


def retry_delay_s_from(rpc_error: grpc.RpcError) -> float | None:
    """The RetryInfo delay of a failed call in seconds, if the server sent one."""
    info = _detail(rpc_error, error_details_pb2.RetryInfo)
    return None if info is None else info.retry_delay.ToNanoseconds() / 1e9


def _abort(context: grpc.ServicerContext, error: Exception, method: str):
    if context.code() not in (None, grpc.StatusCode.OK):
        raise error  # the servicer already aborted with its own status: keep it
    if isinstance(error, grpc.RpcError) and not context.is_active():
        # The call itself ended (a client that cancelled its stream breaks the request
        # iterator): its status is gRPC's (CANCELLED), not an internal error to log. Anything
        # else is aborted below even when the client has gone: gRPC then drops it quietly,
        # where a raised exception would be logged with its traceback.
        raise error
    if isinstance(error, errors.FruitmapError):
        _rejections.log(method, error)
        context.abort_with_status(to_rpc_status(error))
    _log.exception("%s: unexpected error", method)
    context.abort_with_status(
        to_rpc_status(errors.FruitmapError(f"internal error: {error}", reason="INTERNAL"))
    )


class _RejectionLog:
    """One short INFO line per rejected request, at most `per_s` a second; the lines dropped
    are counted in the next one that is written (a flood of bad requests cannot fill a disk)."""

    def __init__(self, per_s: float = 10.0):
        self.per_s = per_s
        self._lock = threading.Lock()
        self._window_start = time.monotonic()
        self._written = 0
        self._dropped = 0

    def log(self, method: str, error: errors.FruitmapError) -> None:
        with self._lock:
            now = time.monotonic()
            if now - self._window_start >= 1.0:
                self._window_start, self._written = now, 0
            if self._written >= self.per_s:
                self._dropped += 1
                return
            self._written += 1
            dropped, self._dropped = self._dropped, 0
        more = f" ({dropped} similar lines dropped)" if dropped else ""
        # Named on the record: both log formats (fruitmap.log_format) write it.
        _log.info(
            "%s: %s [%s]%s",
            clip(method, MAX_METHOD_CHARS),
            clip(error.message, MAX_LOG_CHARS),
            error.reason,
            more,
            extra={"request_id": request_id.current()},
        )


_rejections = _RejectionLog()


def log_rejection(method: str, error: errors.FruitmapError) -> None:
    """The short, rate-limited INFO line of a refused call (shared by every refusal)."""
    _rejections.log(method, error)


def translate_errors(method):
    """Decorates a servicer method (unary or streaming) so raised FruitmapErrors become statuses."""
    if inspect.isgeneratorfunction(method):

        @functools.wraps(method)
        def stream_wrapper(self, request, context):
            try:
                yield from method(self, request, context)
            except Exception as error:
                _abort(context, error, method.__qualname__)

        return stream_wrapper

    @functools.wraps(method)
    def unary_wrapper(self, request, context):
        try:
            return method(self, request, context)
        except Exception as error:
            _abort(context, error, method.__qualname__)

    return unary_wrapper
