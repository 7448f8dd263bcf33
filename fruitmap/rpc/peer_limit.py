"""At most N calls at once per peer, so one client cannot hold every handler thread.

A peer is the identity of its client certificate under mutual TLS (several robots behind one
NAT address stay apart), else its address without the port (the connections of one client are
one peer). A call counts from the moment its handler starts until it ends; a streaming call
(StreamFrames, WatchFruits, ExportMap, reflection, a health Watch) counts while it is open.
Health Checks never count (fruitmap.rpc.probes). A call over the limit is RESOURCE_EXHAUSTED
with reason PEER_LIMIT and a RetryInfo, which fruitmap's retrying clients treat like a busy
worker.
"""

from __future__ import annotations

import threading
import urllib.parse
from collections import Counter

import grpc

from fruitmap import errors
from fruitmap.rpc.handlers import behaviour_of, with_behaviour
from fruitmap.rpc.probes import is_health_check
from fruitmap.rpc.status import to_rpc_status

# When a peer is over its limit the server cannot know when one of its calls ends (a stream may
# stay open for hours); short calls end within a second, so a client comes back after that.
PEER_LIMIT_RETRY_S = 1.0


def peer_identity(context: grpc.ServicerContext) -> str:
    """`cert:<common name>` for a client with a verified certificate, else `address:<ip>`."""
    auth = context.auth_context() or {}
    for key in ("x509_common_name", "x509_subject_alternative_name"):
        if auth.get(key):
            return "cert:" + auth[key][0].decode(errors="replace")
    return "address:" + address_without_port(context.peer() or "")


def address_without_port(peer: str) -> str:
    """`ipv4:10.0.0.7:51234` -> `10.0.0.7`, `ipv6:%5B::1%5D:51234` (gRPC percent-encodes the
    brackets) -> `::1`, an IPv4 client of a dual-stack server `[::ffff:10.0.0.7]` -> `10.0.0.7`;
    others as they are."""
    scheme, _, rest = peer.partition(":")
    rest = urllib.parse.unquote(rest)
    if scheme == "ipv6" and rest.startswith("["):
        address = rest[1:].partition("]")[0]
        return address.removeprefix("::ffff:") if "." in address else address
    if scheme == "ipv4":
        return rest.rpartition(":")[0]
    return peer


class PeerCounts:
    """Calls in progress per peer, at most `limit` each."""

    def __init__(self, limit: int):
        self.limit = limit
        self._lock = threading.Lock()
        self._active: Counter[str] = Counter()

    def try_acquire(self, peer: str) -> bool:
        with self._lock:
            if self._active[peer] >= self.limit:
                return False
            self._active[peer] += 1
            return True

    def release(self, peer: str) -> None:
        with self._lock:
            self._active[peer] -= 1
            if self._active[peer] <= 0:
                del self._active[peer]

    def active(self, peer: str) -> int:
        with self._lock:
            return self._active.get(peer, 0)


class _Slot:
    """One counted call; `release` is called from several places (the handler's return, the
    end of its response stream, the RPC's termination) and counts once."""

    def __init__(self, counts: PeerCounts, peer: str):
        self._counts, self._peer = counts, peer
        self._released = False
        self._lock = threading.Lock()

    def release(self) -> None:
        with self._lock:
            if self._released:
                return
            self._released = True
        self._counts.release(self._peer)


def _released_after(responses, slot: _Slot):
    try:
        yield from responses
    finally:
        slot.release()


class PeerLimitInterceptor(grpc.ServerInterceptor):
    """Refuses a peer's calls beyond `limit` at once (see module doc)."""

    def __init__(self, limit: int):
        if limit < 1:
            raise errors.InvalidArgumentError("a per-peer limit must be >= 1", reason="BAD_CONFIG")
        self.counts = PeerCounts(limit)

    def intercept_service(self, continuation, handler_call_details):
        handler = continuation(handler_call_details)
        if handler is None or is_health_check(handler_call_details.method):
            return handler
        behaviour = behaviour_of(handler)
        streaming_response = handler.response_streaming
        counts = self.counts

        def limited(request_or_iterator, context):
            peer = peer_identity(context)
            if not counts.try_acquire(peer):
                context.abort_with_status(to_rpc_status(_over_limit(counts.limit)))
            slot = _Slot(counts, peer)
            # The RPC's end releases the slot however it ends (a client cancelling a stream
            # leaves its response generator unfinished).
            if not context.add_callback(slot.release):
                slot.release()
                return None
            try:
                result = behaviour(request_or_iterator, context)
            except BaseException:
                slot.release()
                raise
            if not streaming_response:
                slot.release()
                return result
            return _released_after(result, slot)

        return with_behaviour(handler, limited)


def _over_limit(limit: int) -> errors.ResourceExhaustedError:
    return errors.ResourceExhaustedError(
        f"this client already has {limit} calls in progress on this server (--max-calls-per-"
        "peer); retry when one has ended",
        reason="PEER_LIMIT",
        retry_after_s=PEER_LIMIT_RETRY_S,
        metadata={"limit": limit},
    )
