"""A client of CompleterService: domain objects in, domain objects out, retries on busy workers.

Several workers are one channel with gRPC's client-side `round_robin` policy, so consecutive
calls (and retries) spread over the replicas: a static list `host1:port,host2:port` becomes an
`ipv4:` target (host names resolved once, here), and a `dns:///name:port` target (a Kubernetes
headless Service) is re-resolved by gRPC itself. A worker at its concurrency limit answers
RESOURCE_EXHAUSTED with a RetryInfo delay; the client waits that long and retries, a bounded
number of times, as it does (backing off exponentially) on UNAVAILABLE. A RESOURCE_EXHAUSTED
without a RetryInfo (a message over the size limit) is final: sending it again cannot help.
Failures surface as fruitmap.errors with the server's ErrorInfo reason.
"""

from __future__ import annotations

import json
import socket
import time
import uuid

import grpc

from fruitmap import errors
from fruitmap.completer.types import CompletionInput, CompletionResult
from fruitmap.rpc.channel_client import ChannelClient
from fruitmap.rpc.status import STATUS_BY_ERROR, error_info_from, retry_delay_s_from
from fruitmap.v1 import completer_pb2, completer_pb2_grpc

_SERVICE_CONFIG = json.dumps({"loadBalancingConfig": [{"round_robin": {}}]})
_SCHEMES = ("dns:", "ipv4:", "ipv6:", "unix:")
# First match per status code: the most general error class of that code is good enough.
_ERROR_BY_STATUS = {}
for _error_type, _code in STATUS_BY_ERROR:
    _ERROR_BY_STATUS.setdefault(_code, _error_type)


def channel_target(targets: str | list[str]) -> str:
    """One gRPC target for one or several `HOST:PORT` (or a `dns:`/`ipv4:` target as is)."""
    if isinstance(targets, str):
        if targets.startswith(_SCHEMES):
            return targets  # already a gRPC target: gRPC resolves and balances it
        targets = targets.split(",")
    targets = [t.strip() for t in targets if t.strip()]
    if not targets:
        raise errors.InvalidArgumentError("no completer address given", reason="BAD_ADDRESS")
    if len(targets) == 1:
        return targets[0]
    addresses = []
    for target in targets:
        host, sep, port = target.rpartition(":")
        if not sep or not host or not port.isdigit():
            raise errors.InvalidArgumentError(
                f"completer address {target!r} is not HOST:PORT", reason="BAD_ADDRESS"
            )
        try:
            address = socket.gethostbyname(host)
        except OSError as error:
            raise errors.UnavailableError(
                f"cannot resolve completer host {host!r}: {error}", reason="BAD_ADDRESS"
            ) from None
        addresses.append(f"{address}:{port}")
    return "ipv4:" + ",".join(addresses)


def domain_error(rpc_error: grpc.RpcError, service: str = "completer") -> errors.FruitmapError:
    """The fruitmap error a failed call stands for, with the server's reason and metadata."""
    code = rpc_error.code()
    info = error_info_from(rpc_error)
    reason = info.reason if info is not None else code.name
    # Without ErrorInfo the status came from the transport (a server killed mid-call answers
    # UNAVAILABLE, UNKNOWN "Stream removed" or INTERNAL), not from our code.
    metadata = dict(info.metadata) if info is not None else {"error_info": "absent"}
    message = f"{service}: {rpc_error.details()}"
    error_type = _ERROR_BY_STATUS.get(code, errors.FruitmapError)
    if error_type is errors.ResourceExhaustedError:
        return errors.ResourceExhaustedError(
            message, retry_after_s=retry_delay_s_from(rpc_error), reason=reason, metadata=metadata
        )
    return error_type(message, reason=reason, metadata=metadata)


class CompleterClient(ChannelClient):
    """Completes fruits on one or several completer workers.

    Args:
        targets: `HOST:PORT`, a comma-separated list or a list of them, or a `dns:` target.
        max_message_mib: send/receive limit (the server's default is 64 MiB too).
        timeout_s: deadline of each attempt.
        max_attempts: attempts per call on a busy worker or UNAVAILABLE (>= 1).
    """

    def __init__(
        self,
        targets: str | list[str],
        max_message_mib: float = 64.0,
        timeout_s: float = 120.0,
        max_attempts: int = 5,
    ):
        super().__init__(
            channel_target(targets),
            max_message_mib=max_message_mib,
            options=[
                ("grpc.service_config", _SERVICE_CONFIG),
                ("grpc.enable_retries", 0),  # our own loop honours RetryInfo instead
            ],
        )
        self.timeout_s = timeout_s
        self.max_attempts = max(1, int(max_attempts))
        self._stub = completer_pb2_grpc.CompleterServiceStub(self._channel)

    def _call(self, method, request):
        delay_s = 0.1
        for attempt in range(1, self.max_attempts + 1):
            try:
                return method(request, timeout=self.timeout_s, wait_for_ready=attempt > 1)
            except grpc.RpcError as rpc_error:
                hinted_s = retry_delay_s_from(rpc_error)
                busy = (
                    rpc_error.code() == grpc.StatusCode.RESOURCE_EXHAUSTED and hinted_s is not None
                )
                unavailable = rpc_error.code() == grpc.StatusCode.UNAVAILABLE
                if not (busy or unavailable) or attempt == self.max_attempts:
                    raise domain_error(rpc_error) from None
                time.sleep(min(hinted_s if hinted_s is not None else delay_s, 30.0))
                delay_s = min(2.0 * delay_s, 5.0)
        raise AssertionError("unreachable")

    def complete_response(
        self, inp: CompletionInput, include_ply: bool = False, request_id: str | None = None
    ) -> completer_pb2.CompleteResponse:
        """The raw CompleteResponse (PLY bytes in `mesh.ply` when include_ply)."""
        from fruitmap.completer.request_codec import request_from_input

        request = request_from_input(
            inp, include_ply=include_ply, request_id=request_id or uuid.uuid4().hex
        )
        return self._call(self._stub.Complete, request)

    def complete(self, inp: CompletionInput, include_ply: bool = False) -> CompletionResult:
        """Completes one fruit remotely; raises fruitmap.errors on failure."""
        from fruitmap.completer.request_codec import result_from_response

        return result_from_response(self.complete_response(inp, include_ply=include_ply))

    def list_priors(self) -> list:
        """The PriorInfo messages of the worker that answers."""
        return list(self._call(self._stub.ListPriors, completer_pb2.ListPriorsRequest()).priors)

    def server_info(self) -> completer_pb2.GetServerInfoResponse:
        return self._call(self._stub.GetServerInfo, completer_pb2.GetServerInfoRequest())
