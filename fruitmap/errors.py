"""Typed domain errors. Domain code raises these; fruitmap.rpc.status maps them to gRPC codes.

Each error carries a machine-readable `reason` (UPPER_SNAKE_CASE, sent as google.rpc.ErrorInfo)
so a client can act on it without parsing the message.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeVar

_T = TypeVar("_T")


class FruitmapError(Exception):
    """Base class of every error fruitmap raises on purpose."""

    default_reason = "FRUITMAP_ERROR"

    def __init__(self, message: str, *, reason: str | None = None, metadata: dict | None = None):
        super().__init__(message)
        self.message = message
        self.reason = reason or self.default_reason
        self.metadata = {str(k): str(v) for k, v in (metadata or {}).items()}


class InvalidArgumentError(FruitmapError):
    """The request itself is wrong (shape, dtype, NaN, sizes that disagree...)."""

    default_reason = "INVALID_ARGUMENT"


class NotFoundError(FruitmapError):
    """A named thing (species, session, fruit) does not exist."""

    default_reason = "NOT_FOUND"


class AlreadyExistsError(FruitmapError):
    default_reason = "ALREADY_EXISTS"


class FailedPreconditionError(FruitmapError):
    """The request is well formed but the system is not in a state to serve it."""

    default_reason = "FAILED_PRECONDITION"


class ResourceExhaustedError(FruitmapError):
    """Too much: a message too large, or a worker at its concurrency limit."""

    default_reason = "RESOURCE_EXHAUSTED"

    def __init__(self, message: str, *, retry_after_s: float | None = None, **kwargs):
        super().__init__(message, **kwargs)
        self.retry_after_s = retry_after_s


class UnauthenticatedError(FruitmapError):
    """The call carries no valid credentials (a bearer token missing or not accepted)."""

    default_reason = "UNAUTHENTICATED"


class UnavailableError(FruitmapError):
    """A dependency (a completer, say) cannot be reached; retrying later may work."""

    default_reason = "UNAVAILABLE"


class DeadlineExceededError(FruitmapError):
    default_reason = "DEADLINE_EXCEEDED"


class CancelledError(FruitmapError):
    default_reason = "CANCELLED"


class FittingError(FruitmapError):
    """The optimisation could not produce a result (e.g. no usable point survived cleaning)."""

    default_reason = "FITTING_FAILED"


def look_up(table: Mapping[str, _T], name: str, message: str, *, reason: str) -> _T:
    """`table[name]`, or NotFoundError `reason` with `message` followed by the known names."""
    try:
        return table[name]
    except KeyError:
        known = ", ".join(sorted(table))
        raise NotFoundError(f"{message}: {known}", reason=reason) from None
