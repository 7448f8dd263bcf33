"""Undecodable requests are INVALID_ARGUMENT, not INTERNAL.

gRPC decodes a request before any servicer code runs, and answers a message that is not valid
protobuf with INTERNAL ("Exception deserializing request!") and a logged traceback: to a client
that reads as a server fault worth retrying. This interceptor decodes instead and turns a failure
into INVALID_ARGUMENT with the reason UNDECODABLE_REQUEST; in a request stream it ends the stream
with that status, naming the message (the ones before it were handled as usual).
"""

from __future__ import annotations

import grpc

from fruitmap import errors
from fruitmap.rpc.status import to_rpc_status


class _Undecodable:
    """Stands for a message that failed to decode (what the deserializer returns instead)."""

    def __init__(self, problem: str, size: int):
        self.problem = problem
        self.size = size

    def error(self, method: str, index: int | None = None) -> errors.InvalidArgumentError:
        which = "the request" if index is None else f"message {index} of the request stream"
        return errors.InvalidArgumentError(
            f"{method}: {which} is not a valid protobuf message ({self.size} bytes): "
            f"{self.problem}",
            reason="UNDECODABLE_REQUEST",
            metadata={"bytes": str(self.size)},
        )


def _safe(deserializer):
    def deserialize(data: bytes):
        try:
            return deserializer(data)
        except Exception as problem:  # protobuf raises DecodeError, or others on odd input
            return _Undecodable(type(problem).__name__, len(data))

    return deserialize


def _checked_stream(requests, method: str):
    for index, request in enumerate(requests):
        if isinstance(request, _Undecodable):
            raise request.error(method, index)
        yield request


class UndecodableRequestInterceptor(grpc.ServerInterceptor):
    """Wraps every method handler so that bad bytes become INVALID_ARGUMENT (see module doc)."""

    def intercept_service(self, continuation, handler_call_details):
        handler = continuation(handler_call_details)
        if handler is None or handler.request_deserializer is None:
            return handler
        method = handler_call_details.method
        deserialize = _safe(handler.request_deserializer)
        serialize = handler.response_serializer
        if handler.request_streaming:
            behaviour = handler.stream_stream or handler.stream_unary

            def streaming(requests, context):
                return behaviour(_checked_stream(requests, method), context)

            make = (
                grpc.stream_stream_rpc_method_handler
                if handler.response_streaming
                else grpc.stream_unary_rpc_method_handler
            )
            return make(streaming, request_deserializer=deserialize, response_serializer=serialize)

        behaviour = handler.unary_stream or handler.unary_unary

        def unary(request, context):
            if isinstance(request, _Undecodable):
                context.abort_with_status(to_rpc_status(request.error(method)))
            return behaviour(request, context)

        make = (
            grpc.unary_stream_rpc_method_handler
            if handler.response_streaming
            else grpc.unary_unary_rpc_method_handler
        )
        return make(unary, request_deserializer=deserialize, response_serializer=serialize)
