"""How a fruitmap client retries a call: a time budget, full jitter, the server's hint as a floor.

A call is retried while the worker answers "busy" (RESOURCE_EXHAUSTED with a RetryInfo) or the
transport answers UNAVAILABLE, until its time budget (the call's deadline) is spent. A wait is
a uniformly random share of an exponentially growing back-off ("full jitter", Brooker,
*Exponential Backoff and Jitter*, AWS Architecture Blog 2015), or, when the server hinted a
delay, that delay plus a random share of half of it: clients refused together come back at
different moments instead of in lockstep. When no worker
answers at all for `connect_window_s`, the call fails at once with UNAVAILABLE instead of
waiting out its deadline.
"""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import grpc

from fruitmap import errors
from fruitmap.rpc.status import retry_delay_s_from


@dataclass(frozen=True)
class RetryPolicy:
    """Retry settings of a client (all in seconds).

    budget_s: total time of one call, all attempts and waits included (its deadline).
    connect_window_s: UNAVAILABLE this long, with no answer from any worker, ends the call.
    base_s, cap_s: the back-off's first and largest bound.
    max_attempts: at most this many attempts (None: as many as the budget allows).
    """

    budget_s: float = 120.0
    connect_window_s: float = 10.0
    base_s: float = 0.1
    cap_s: float = 5.0
    max_attempts: int | None = None
    rng: random.Random = field(default_factory=random.Random, compare=False, repr=False)

    def __post_init__(self):
        if not (self.budget_s > 0 and self.connect_window_s > 0):
            raise errors.InvalidArgumentError(
                "a retry budget and connect window must be > 0 s", reason="BAD_RETRY_POLICY"
            )
        if not (0 < self.base_s <= self.cap_s):
            raise errors.InvalidArgumentError(
                "retry back-off needs 0 < base_s <= cap_s", reason="BAD_RETRY_POLICY"
            )
        if self.max_attempts is not None and self.max_attempts < 1:
            raise errors.InvalidArgumentError(
                "max_attempts must be >= 1 (or None)", reason="BAD_RETRY_POLICY"
            )

    def wait_s(self, retry: int, hint_s: float | None) -> float:
        """The wait before retry number `retry` (0 = the first). Without a hint, a uniform draw
        in [0, min(cap, base * 2^retry)); with one, the hint plus a draw in [0, hint / 2): the
        server already spaces the callers it refuses, the draw only parts those it told the
        same time, and a wider one would leave slots idle while callers sleep."""
        if hint_s:
            return hint_s + self.rng.uniform(0.0, min(self.cap_s, hint_s / 2))
        return self.rng.uniform(0.0, min(self.cap_s, self.base_s * 2.0**retry))


@dataclass
class RetryStats:
    """What the retries of one client did (for logs and drills); its threads share it."""

    calls: int = 0
    retries_busy: int = 0
    retries_unavailable: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def count(self, what: str) -> None:
        """Adds one to `calls`, `retries_busy` or `retries_unavailable`."""
        with self._lock:
            setattr(self, what, getattr(self, what) + 1)


def call_with_retries(
    attempt: Callable[[float], object],
    policy: RetryPolicy,
    to_error: Callable[[grpc.RpcError], errors.FruitmapError],
    stats: RetryStats | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
):
    """Runs `attempt(timeout_s)` until it returns, retrying busy and unavailable answers
    within `policy`. Any other failure, and the last one when the budget or the connect window
    runs out, is raised as `to_error(rpc_error)`."""
    start = clock()
    deadline = start + policy.budget_s
    unreachable_since: float | None = None
    retry = 0
    if stats is not None:
        stats.count("calls")
    while True:
        try:
            return attempt(max(deadline - clock(), 0.001))
        except grpc.RpcError as rpc_error:
            now = clock()
            code = rpc_error.code()
            hint_s = retry_delay_s_from(rpc_error)
            if code == grpc.StatusCode.RESOURCE_EXHAUSTED and hint_s is not None:
                unreachable_since = None  # a worker answered: it is only busy
                kind = "busy"
            elif code == grpc.StatusCode.UNAVAILABLE:
                unreachable_since = now if unreachable_since is None else unreachable_since
                if now - unreachable_since >= policy.connect_window_s:
                    raise _unreachable(to_error(rpc_error), policy) from None
                kind = "unavailable"
            else:
                raise to_error(rpc_error) from None
            if policy.max_attempts is not None and retry + 1 >= policy.max_attempts:
                raise to_error(rpc_error) from None
            wait_s = policy.wait_s(retry, hint_s)
            if now + wait_s >= deadline:
                raise to_error(rpc_error) from None  # no attempt would fit in the budget
            if unreachable_since is not None:
                # Do not sleep past the connect window: the next attempt decides it.
                wait_s = min(wait_s, max(unreachable_since + policy.connect_window_s - now, 0.0))
            if stats is not None:
                stats.count(f"retries_{kind}")
            sleep(wait_s)
            retry += 1


def _unreachable(error: errors.FruitmapError, policy: RetryPolicy) -> errors.UnavailableError:
    return errors.UnavailableError(
        f"{error.message} (no worker answered for {policy.connect_window_s:g} s)",
        reason="NO_WORKER_REACHABLE",
        metadata={**error.metadata, "connect_window_s": f"{policy.connect_window_s:g}"},
    )
