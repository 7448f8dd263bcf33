"""Frozen fruits to a completer, on worker threads: ingest never waits for a completion.

The queue holds submap ids only; a fruit's request (surface points and views) is built when a
worker takes it, so a long queue costs no memory and a fruit seen again while it waited is
completed with what it saw meanwhile (or not at all, if it is being tracked again). A failure
that may pass (a worker unreachable, busy or slow) puts the fruit back in the queue after a
back-off, so no fruit is lost while completers are down; any other failure is final and
reported as the fruit's status.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from fruitmap.completer.types import CompletionInput, CompletionResult
from fruitmap.errors import (
    DeadlineExceededError,
    FruitmapError,
    ResourceExhaustedError,
    UnavailableError,
)

_log = logging.getLogger(__name__)

TRANSIENT_ERRORS = (UnavailableError, DeadlineExceededError, ResourceExhaustedError)
RETRY_DELAY_S = (0.5, 30.0)  # first and largest back-off after a transient failure
# A status without the server's ErrorInfo came from the transport (a worker killed mid-call
# can answer UNKNOWN "Stream removed"): retried too, but this many times at most, in case it
# is something that will not pass.
MAX_TRANSPORT_RETRIES = 10


def is_transient(error: FruitmapError, attempt: int) -> bool:
    if isinstance(error, ResourceExhaustedError) and error.retry_after_s is None:
        return False  # over a limit (message size, work budget): the same request fails again
    if isinstance(error, TRANSIENT_ERRORS):
        return True
    return error.metadata.get("error_info") == "absent" and attempt <= MAX_TRANSPORT_RETRIES


@dataclass
class Job:
    submap_id: int
    generation: int
    inp: CompletionInput


# (submap id) -> the job to run now, or None when the fruit no longer needs it.
BuildJob = Callable[[int], Job | None]
# (job, result or None, error or None); called on the worker thread.
OnDone = Callable[[Job, CompletionResult | None, FruitmapError | None], None]


class CompletionQueue:
    def __init__(self, completer, build_job: BuildJob, on_done: OnDone, *, workers: int = 1):
        self._completer = completer
        self._build_job = build_job
        self._on_done = on_done
        self._queue: deque[int] = deque()
        self._queued: set[int] = set()
        self._running = 0
        self._retries: dict[int, int] = {}
        self._delayed: set[int] = set()  # waiting out a back-off before they are queued again
        self.requeued = 0  # transient failures put back after a back-off, ever (a counter)
        self._condition = threading.Condition()
        self._closing = False
        self._threads = [
            threading.Thread(target=self._work, name=f"completion-{i}", daemon=True)
            for i in range(max(1, int(workers)))
        ]
        for thread in self._threads:
            thread.start()

    def submit(self, submap_id: int) -> None:
        """Queue a fruit (once: a fruit already waiting keeps its place)."""
        with self._condition:
            if submap_id not in self._queued:
                self._queued.add(submap_id)
                self._queue.append(submap_id)
                self._condition.notify()

    @property
    def pending(self) -> int:
        """Fruits waiting, backing off or being completed."""
        with self._condition:
            return len(self._queue) + self._running + len(self._delayed)

    @property
    def running(self) -> int:
        """Fruits being completed now."""
        with self._condition:
            return self._running

    def wait_idle(self, timeout_s: float | None = None) -> bool:
        """Blocks until nothing is waiting or running; False on timeout."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._condition:
            while self._queue or self._running or self._delayed:
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return False
                self._condition.wait(remaining if remaining is not None else 1.0)
            return True

    def close(self) -> None:
        """Stops the workers after their current job (what waits stays unprocessed)."""
        with self._condition:
            self._closing = True
            self._condition.notify_all()
        for thread in self._threads:
            thread.join()

    def _resubmit(self, submap_id: int) -> None:
        self.submit(submap_id)
        with self._condition:
            self._delayed.discard(submap_id)

    def _work(self) -> None:
        while True:
            with self._condition:
                while not self._queue and not self._closing:
                    self._condition.wait()
                if self._closing:
                    return
                submap_id = self._queue.popleft()
                self._queued.discard(submap_id)
                self._running += 1
            try:
                self._run(submap_id)
            finally:
                with self._condition:
                    self._running -= 1
                    self._condition.notify_all()

    def _run(self, submap_id: int) -> None:
        try:
            job = self._build_job(submap_id)
        except Exception:  # a bug building one request must not stop the worker
            _log.exception("fruit submap %d: its request could not be built", submap_id)
            return
        if job is None:
            return
        try:
            result = self._completer.complete(job.inp)
        except FruitmapError as error:
            attempt = self._retries.get(submap_id, 0) + 1
            if not is_transient(error, attempt):
                self._retries.pop(submap_id, None)
                self._on_done(job, None, error)
                return
            self._retries[submap_id] = attempt
            delay = min(RETRY_DELAY_S[0] * 2 ** (attempt - 1), RETRY_DELAY_S[1])
            _log.warning(
                "fruit submap %d: completion failed (%s), retry %d in %.1f s",
                submap_id,
                error.reason,
                attempt,
                delay,
            )
            with self._condition:
                self._delayed.add(submap_id)
                self.requeued += 1
            timer = threading.Timer(delay, self._resubmit, args=(submap_id,))
            timer.daemon = True
            timer.start()
            return
        except Exception as error:  # a bug in a completer must not kill the worker
            _log.exception("fruit submap %d: completion crashed", submap_id)
            self._on_done(job, None, FruitmapError(f"completion crashed: {error!r}"[:500]))
            return
        self._retries.pop(submap_id, None)
        self._on_done(job, result, None)
