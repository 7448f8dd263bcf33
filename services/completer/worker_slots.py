"""A worker's completion slots, and when a refused caller should come back.

A worker runs at most `max_concurrent` completions and refuses the rest at once (a request does
not wait on the server: a caller with another replica should use it). The refusal says when to
retry: the soonest a running completion should end, plus one typical completion per
`max_concurrent` for every caller refused before this one that is still waiting. Callers are
recognised by their request id across retries, so a waiting queue forms in the order callers
were first refused and the hints space them out instead of sending them all back together. A
client that balances over several workers says how many (request metadata `fruitmap-replicas`):
each of them queues the same callers, so the wait for the ones ahead is divided among them. A
caller that stops retrying leaves the queue after a while (`forget_after_s` past its hint).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from fruitmap.errors import ResourceExhaustedError

# Before the first completion ends, a median fruit on 2 CPU cores (docs/benchmarks.md). A guess
# too low costs a caller an extra cheap refusal; one too high leaves slots idle while the queue
# sleeps, so err low.
INITIAL_TYPICAL_S = 0.25
TYPICAL_RATE = 0.2  # exponential moving average weight of the newest duration
MIN_RETRY_S, MAX_RETRY_S = 0.05, 30.0


class WorkerSlots:
    """Slots of one worker: `acquire` (or ResourceExhaustedError WORKER_BUSY with a retry
    hint), `release` (with the duration learnt from completed requests only)."""

    def __init__(
        self,
        max_concurrent: int,
        *,
        forget_after_s: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.max_concurrent = max_concurrent
        self.forget_after_s = forget_after_s
        self.typical_s = INITIAL_TYPICAL_S
        self._completed = 0
        self._clock = clock
        self._lock = threading.Lock()
        self._started_at: dict[int, float] = {}  # slot token -> start time
        self._next_token = 0
        # Refused callers still expected back, in the order they were first refused:
        # request id -> the time after which they count as gone.
        self._waiting: dict[str, float] = {}

    @property
    def active(self) -> int:
        with self._lock:
            return len(self._started_at)

    @property
    def waiting(self) -> int:
        with self._lock:
            self._forget(self._clock())
            return len(self._waiting)

    def acquire(self, request_id: str = "", replicas: int = 1) -> int:
        """A slot token, without waiting; raises WORKER_BUSY with a retry hint when full.
        `replicas`: how many workers the caller spreads its retries over (its client says so);
        the queue ahead of it is served by all of them, so it waits 1 / replicas as long."""
        with self._lock:
            now = self._clock()
            self._forget(now)
            if len(self._started_at) < self.max_concurrent:
                self._waiting.pop(request_id, None)
                self._next_token += 1
                self._started_at[self._next_token] = now
                return self._next_token
            retry_after_s = self._hint(now, request_id, max(1, replicas))
            if request_id:
                self._waiting[request_id] = now + retry_after_s + self.forget_after_s
            raise ResourceExhaustedError(
                f"worker busy: {len(self._started_at)} of {self.max_concurrent} completions "
                f"running, {len(self._waiting)} callers waiting; retry in {retry_after_s:.2f} s "
                "or use another replica",
                retry_after_s=retry_after_s,
                reason="WORKER_BUSY",
                metadata={
                    "active": str(len(self._started_at)),
                    "max_concurrent": str(self.max_concurrent),
                    "waiting": str(len(self._waiting)),
                },
            )

    def release(self, token: int, completed: bool = False) -> None:
        with self._lock:
            duration_s = self._clock() - self._started_at.pop(token)
            if not completed:  # rejected or stopped requests say nothing about a fit's duration
                return
            if self._completed == 0:
                self.typical_s = duration_s  # the first measurement beats the initial guess
            else:
                self.typical_s += TYPICAL_RATE * (duration_s - self.typical_s)
            self._completed += 1

    def _hint(self, now: float, request_id: str, replicas: int) -> float:
        soonest = min(self.typical_s - (now - t) for t in self._started_at.values())
        ahead = list(self._waiting).index(request_id) if request_id in self._waiting else None
        ahead = len(self._waiting) if ahead is None else ahead
        # Every worker sees every waiting caller of a round-robin client, so the callers ahead
        # are shared between the `replicas` workers.
        queued_s = ahead * self.typical_s / (self.max_concurrent * replicas)
        return min(max(soonest, MIN_RETRY_S) + queued_s, MAX_RETRY_S)

    def _forget(self, now: float) -> None:
        for request_id in [r for r, gone_at in self._waiting.items() if gone_at < now]:
            del self._waiting[request_id]
