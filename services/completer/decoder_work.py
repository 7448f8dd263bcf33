"""How much decoder work one completion does: points decoded with and without Jacobians.

The completer's cost floor is its decoder work at the decoder's large-batch rate; everything
above it is overhead (small batches, bookkeeping, assembly). `counting()` collects, for the
code it wraps on this thread, every decoder call made through fruitmap.completer.decoding:
points decoded forward-only (SDF values), points decoded with their Jacobians, and the number
of calls. A context variable keeps concurrent completions on other threads apart.
"""

from __future__ import annotations

import contextvars
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass


@dataclass
class DecoderWork:
    forward_points: int = 0  # SDF values only
    jacobian_points: int = 0  # SDF values and Jacobians w.r.t. point and latent
    forward_calls: int = 0
    jacobian_calls: int = 0

    def to_json(self) -> dict[str, int]:
        return asdict(self)


_CURRENT: contextvars.ContextVar[DecoderWork | None] = contextvars.ContextVar(
    "fruitmap_decoder_work", default=None
)


@contextmanager
def counting() -> Iterator[DecoderWork]:
    """Count the decoder work done inside the block (nested blocks count into their own)."""
    work = DecoderWork()
    token = _CURRENT.set(work)
    try:
        yield work
    finally:
        _CURRENT.reset(token)


def record_forward(points: int) -> None:
    work = _CURRENT.get()
    if work is not None:
        work.forward_points += points
        work.forward_calls += 1


def record_jacobian(points: int) -> None:
    work = _CURRENT.get()
    if work is not None:
        work.jacobian_points += points
        work.jacobian_calls += 1
