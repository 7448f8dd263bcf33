"""Fruit change feeds for WatchFruits: a slow watcher never slows ingest.

Each watcher keeps the set of fruit ids that changed since it last sent them, not a queue of
events: a notification adds an id to a set (bounded by the number of fruits, never blocking),
and the watcher sends each fruit's state as it is when it gets to it. A watcher that falls
behind skips intermediate states, never the latest one.
"""

from __future__ import annotations

import threading


class Watcher:
    def __init__(self, hub: WatchHub):
        self._hub = hub
        self._pending: set[int] = set()
        self._condition = threading.Condition()
        self._ended = False

    def notify(self, fruit_id: int) -> None:
        with self._condition:
            self._pending.add(fruit_id)
            self._condition.notify()

    def end(self) -> None:
        with self._condition:
            self._ended = True
            self._condition.notify()

    def next_ids(self, timeout_s: float) -> tuple[list[int], bool]:
        """(fruit ids that changed, sorted; whether the feed has ended), after up to
        `timeout_s` of waiting for one."""
        with self._condition:
            if not self._pending and not self._ended:
                self._condition.wait(timeout_s)
            ids = sorted(self._pending)
            self._pending.clear()
            return ids, self._ended and not ids

    def close(self) -> None:
        self._hub.remove(self)


class WatchHub:
    """The watchers of one session."""

    def __init__(self):
        self._watchers: set[Watcher] = set()
        self._lock = threading.Lock()
        self._ended = False

    def subscribe(self, existing: list[int] = ()) -> Watcher:
        watcher = Watcher(self)
        for fruit_id in existing:
            watcher.notify(fruit_id)
        with self._lock:
            if self._ended:
                watcher.end()
            self._watchers.add(watcher)
        return watcher

    def remove(self, watcher: Watcher) -> None:
        with self._lock:
            self._watchers.discard(watcher)

    def publish(self, fruit_id: int) -> None:
        with self._lock:
            watchers = list(self._watchers)
        for watcher in watchers:
            watcher.notify(fruit_id)

    def end(self) -> None:
        """No more changes will come (the session is closed and done, or the server stops)."""
        with self._lock:
            self._ended = True
            watchers = list(self._watchers)
        for watcher in watchers:
            watcher.end()
