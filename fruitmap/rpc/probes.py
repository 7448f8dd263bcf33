"""The methods that stay open to anyone: health checks and server reflection.

A load balancer's or kubelet's health probe carries no token and must never be refused for
being one call too many, or a busy or locked-down server would be taken out of service.
Reflection only describes the API, whose protos are public, and lets `grpcurl list` work
without credentials; it needs no token but, unlike health, counts against the per-peer limit
(it is a stream a client could hold open).
"""

from __future__ import annotations

HEALTH_PREFIX = "/grpc.health.v1.Health/"
REFLECTION_PREFIXES = (
    "/grpc.reflection.v1alpha.ServerReflection/",
    "/grpc.reflection.v1.ServerReflection/",
)


def is_health(method: str) -> bool:
    """A grpc.health.v1 call (Check or Watch)."""
    return method.startswith(HEALTH_PREFIX)


def needs_no_token(method: str) -> bool:
    """Health and reflection calls: answered without a bearer token."""
    return is_health(method) or method.startswith(REFLECTION_PREFIXES)
