"""A client of CompleterService: domain objects in, domain objects out, retries on busy workers.

Several workers are one channel with gRPC's client-side `round_robin` policy, so consecutive
calls (and retries) spread over the replicas: a static list `host1:port,host2:port` becomes an
`ipv4:` target (host names resolved once, here), and a `dns:///name:port` target (a Kubernetes
headless Service) is re-resolved by gRPC itself. A worker at its concurrency limit answers
RESOURCE_EXHAUSTED with a RetryInfo delay; the client retries that and UNAVAILABLE within one
time budget per call, waiting at least the hinted delay plus a random share of an exponential
back-off (fruitmap.rpc.retry), and gives up with UNAVAILABLE as soon as no worker has answered
for `connect_window_s`. A RESOURCE_EXHAUSTED without a RetryInfo (a message over the size limit)
is final: sending it again cannot help. Failures surface as fruitmap.errors with the server's
ErrorInfo reason.
"""

from __future__ import annotations

import json
import socket
import uuid

import grpc

from fruitmap import errors
from fruitmap.completer.types import CompletionInput, CompletionResult
from fruitmap.rpc import request_id as request_ids
from fruitmap.rpc.channel_client import ChannelClient
from fruitmap.rpc.client_security import ClientSecurity
from fruitmap.rpc.retry import RetryPolicy, RetryStats, call_with_retries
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
        timeout_s: the time budget of one call, every retry included (its deadline).
        connect_window_s: fail with UNAVAILABLE once no worker has answered for this long.
        max_attempts: at most this many attempts per call (None: as many as the budget allows).
        retry: the whole retry policy instead of `timeout_s` and `connect_window_s`.
        security: TLS and bearer token (fruitmap.rpc.client_security; default plaintext).
    """

    def __init__(
        self,
        targets: str | list[str],
        max_message_mib: float = 64.0,
        timeout_s: float = 120.0,
        max_attempts: int | None = None,
        *,
        connect_window_s: float = 10.0,
        retry: RetryPolicy | None = None,
        security: ClientSecurity | None = None,
    ):
        target = channel_target(targets)
        # The workers a round-robin list spreads calls over (a dns: target: unknown, 1), sent
        # with each call so that a busy worker's hint shares the queue among them.
        self.replicas = len(target.split(",")) if target.startswith("ipv4:") else 1
        super().__init__(
            target,
            max_message_mib=max_message_mib,
            options=[
                ("grpc.service_config", _SERVICE_CONFIG),
                # Our own loop honours RetryInfo, jitters and keeps one budget per call; gRPC's
                # retry policy can do neither of the first two.
                ("grpc.enable_retries", 0),
            ],
            security=security,
        )
        self.retry = retry or RetryPolicy(
            budget_s=timeout_s, connect_window_s=connect_window_s, max_attempts=max_attempts
        )
        self.timeout_s = self.retry.budget_s
        self.retry_stats = RetryStats()
        self._stub = completer_pb2_grpc.CompleterServiceStub(self._channel)

    def _call(self, method, request, rid: str | None = None):
        # One request id for every attempt: the worker's busy queue recognises the caller by
        # it, and the server's log lines of all attempts name it (fruitmap.rpc.request_id).
        metadata = (
            ("fruitmap-replicas", str(self.replicas)),
            *request_ids.metadata(rid or request_ids.new_request_id()),
        )

        def attempt(timeout_s: float):
            return method(request, timeout=timeout_s, metadata=metadata)

        return call_with_retries(attempt, self.retry, domain_error, self.retry_stats)

    def complete_response(
        self, inp: CompletionInput, include_ply: bool = False, request_id: str | None = None
    ) -> completer_pb2.CompleteResponse:
        """The raw CompleteResponse (PLY bytes in `mesh.ply` when include_ply)."""
        from fruitmap.completer.request_codec import request_from_input

        rid = request_id or uuid.uuid4().hex
        request = request_from_input(inp, include_ply=include_ply, request_id=rid)
        return self._call(self._stub.Complete, request, rid)

    def complete(self, inp: CompletionInput, include_ply: bool = False) -> CompletionResult:
        """Completes one fruit remotely; raises fruitmap.errors on failure."""
        from fruitmap.completer.request_codec import result_from_response

        return result_from_response(self.complete_response(inp, include_ply=include_ply))

    def list_priors(self) -> list:
        """The PriorInfo messages of the worker that answers."""
        return list(self._call(self._stub.ListPriors, completer_pb2.ListPriorsRequest()).priors)

    def server_info(self) -> completer_pb2.GetServerInfoResponse:
        return self._call(self._stub.GetServerInfo, completer_pb2.GetServerInfoRequest())
