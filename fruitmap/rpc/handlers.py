"""Method handlers rebuilt by server interceptors: the same kind of RPC, other behaviour.

A grpc.RpcMethodHandler has one of four behaviours (unary or streaming request, unary or
streaming response); an interceptor that wraps or replaces it has to build a handler of the
same kind, or gRPC would read the call's messages the wrong way.
"""

from __future__ import annotations

from collections.abc import Callable

import grpc

_MAKERS = {
    (False, False): grpc.unary_unary_rpc_method_handler,
    (False, True): grpc.unary_stream_rpc_method_handler,
    (True, False): grpc.stream_unary_rpc_method_handler,
    (True, True): grpc.stream_stream_rpc_method_handler,
}


def behaviour_of(handler: grpc.RpcMethodHandler) -> Callable:
    """The one behaviour a handler has (its function of request(s) and context)."""
    return (
        handler.unary_unary or handler.unary_stream or handler.stream_unary or handler.stream_stream
    )


def with_behaviour(handler: grpc.RpcMethodHandler, behaviour: Callable) -> grpc.RpcMethodHandler:
    """A handler of the same kind and message types as `handler` that runs `behaviour`."""
    make = _MAKERS[(handler.request_streaming, handler.response_streaming)]
    return make(
        behaviour,
        request_deserializer=handler.request_deserializer,
        response_serializer=handler.response_serializer,
    )


def aborting(
    handler: grpc.RpcMethodHandler | None,
    status: grpc.Status,
    *,
    before: Callable[[], None] | None = None,
) -> grpc.RpcMethodHandler:
    """A handler that ends the call with `status` before reading or decoding any request (the
    kind of `handler`; unary if the method is unknown, so no caller learns which exist).
    `before` runs first, inside the call (where its request id is known)."""

    def abort(_request_or_iterator, context):
        if before is not None:
            before()
        context.abort_with_status(status)

    streaming = (
        (handler.request_streaming, handler.response_streaming) if handler else (False, False)
    )
    return _MAKERS[streaming](abort)
