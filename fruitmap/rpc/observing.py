"""The interceptor that observes every call: its request id, its status code, its duration.

It wraps each method handler's behaviour (grpc's sync server runs the behaviour on a pool
thread, so the request id must be set inside it, not in `intercept_service`): the request id of
the call's metadata (fruitmap.rpc.request_id) is echoed in the initial metadata and is current
while the handler runs; the status code and duration are counted when the call ends, for a
response stream when the stream ends. A handler sets its code in one of three ways: it returns
(OK, or whatever `context.set_code` said), `context.abort` raises after setting the code, or an
unexpected exception escapes (gRPC answers UNKNOWN).
"""

from __future__ import annotations

import time
from collections.abc import Iterable

import grpc
from google.protobuf import descriptor_pool

from fruitmap.rpc import request_id
from fruitmap.rpc.metrics import RpcMetrics

OTHER_METHOD = "other"


def full_method_names(service_names: Iterable[str]) -> set[str]:
    """`/package.Service/Method` of every method of the services (their generated code must be
    imported: the names come from protobuf's default descriptor pool)."""
    pool = descriptor_pool.Default()
    names = set()
    for service in service_names:
        for method in pool.FindServiceByName(service).methods:
            names.add(f"/{service}/{method.name}")
    return names


def _code(context, default: grpc.StatusCode) -> grpc.StatusCode:
    """The code the call ends with: the one set, else, when the call ended before the handler
    did (a watch that returns once the client has gone), what the client saw, else `default`."""
    code = context.code()
    if isinstance(code, grpc.StatusCode):
        return code
    if not context.is_active():
        remaining_s = context.time_remaining()
        past_deadline = remaining_s is not None and remaining_s <= 0
        return grpc.StatusCode.DEADLINE_EXCEEDED if past_deadline else grpc.StatusCode.CANCELLED
    return default


class ObservingInterceptor(grpc.ServerInterceptor):
    """Request ids, and the RPC metrics of `metrics` (see module doc). Calls of a method not
    in `methods` are counted as OTHER_METHOD: a method name is the client's, and a label per
    invented name would grow the metrics without bound."""

    def __init__(self, metrics: RpcMetrics, methods: Iterable[str] | None = None):
        self.metrics = metrics
        self.methods = None if methods is None else frozenset(methods)

    def intercept_service(self, continuation, handler_call_details):
        handler = continuation(handler_call_details)
        if handler is None:
            return None  # unknown method: gRPC answers UNIMPLEMENTED itself
        method = handler_call_details.method
        if self.methods is not None and method not in self.methods:
            method = OTHER_METHOD
        rid = request_id.from_metadata(handler_call_details.invocation_metadata)
        if handler.response_streaming:
            behaviour = handler.unary_stream or handler.stream_stream
            wrapped = self._streaming(behaviour, method, rid)
        else:
            behaviour = handler.unary_unary or handler.stream_unary
            wrapped = self._unary(behaviour, method, rid)
        make = {
            (False, False): grpc.unary_unary_rpc_method_handler,
            (False, True): grpc.unary_stream_rpc_method_handler,
            (True, False): grpc.stream_unary_rpc_method_handler,
            (True, True): grpc.stream_stream_rpc_method_handler,
        }[(handler.request_streaming, handler.response_streaming)]
        return make(
            wrapped,
            request_deserializer=handler.request_deserializer,
            response_serializer=handler.response_serializer,
        )

    def _unary(self, behaviour, method: str, rid: str):
        def unary(request, context):
            scope = request_id.context_with(rid)
            start = time.perf_counter()
            code = grpc.StatusCode.UNKNOWN
            try:
                context.send_initial_metadata(request_id.metadata(rid))
                response = scope.run(behaviour, request, context)
                code = _code(context, grpc.StatusCode.OK)
                return response
            except BaseException:
                code = _code(context, grpc.StatusCode.UNKNOWN)
                raise
            finally:
                self.metrics.observe(method, code, time.perf_counter() - start)

        return unary

    def _streaming(self, behaviour, method: str, rid: str):
        def streaming(request, context):
            scope = request_id.context_with(rid)
            start = time.perf_counter()
            code = grpc.StatusCode.UNKNOWN
            responses = None
            try:
                context.send_initial_metadata(request_id.metadata(rid))
                # Each step of the handler's generator runs with the request id current.
                responses = iter(scope.run(behaviour, request, context))
                while True:
                    try:
                        response = scope.run(next, responses)
                    except StopIteration:
                        break
                    yield response
                code = _code(context, grpc.StatusCode.OK)
            except GeneratorExit:
                # gRPC dropped the stream (the client cancelled or went away).
                code = grpc.StatusCode.CANCELLED
                close = getattr(responses, "close", None)
                if close is not None:
                    scope.run(close)
                raise
            except BaseException:
                code = _code(context, grpc.StatusCode.UNKNOWN)
                raise
            finally:
                self.metrics.observe(method, code, time.perf_counter() - start)

        return streaming
