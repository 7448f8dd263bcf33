"""The calls that stay open to anyone: health checks.

A load balancer's or kubelet's health probe carries no token and must never be refused for
being one call too many, or a busy or locked-down server would be taken out of service. Only
`Check` is exempt from the per-peer limit: a `Watch` is a stream that holds a handler thread
while open, so it counts like any stream (and a server holds at most a few open at once,
fruitmap.rpc.ending_health). Reflection needs the token when the server requires one
(`grpcurl -H 'authorization: Bearer ...'`): its stream too holds a thread while open.
"""

from __future__ import annotations

HEALTH_PREFIX = "/grpc.health.v1.Health/"
HEALTH_CHECK = HEALTH_PREFIX + "Check"


def is_health(method: str) -> bool:
    """A grpc.health.v1 call (Check or Watch)."""
    return method.startswith(HEALTH_PREFIX)


def is_health_check(method: str) -> bool:
    """The unary health Check, which probes poll."""
    return method == HEALTH_CHECK


def needs_no_token(method: str) -> bool:
    """Health calls: answered without a bearer token."""
    return is_health(method)
