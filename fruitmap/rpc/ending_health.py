"""grpc.health.v1 whose Watch streams a stopping server can end.

grpc_health's HealthServicer keeps a Watch open until the client leaves: at shutdown the
server waits the whole grace period for it, then cancels it. `end_watches` ends every open
Watch (and any opened later) after the statuses it was sent, NOT_SERVING among them once
`enter_graceful_shutdown` ran: the client sees the server going and an OK end of the stream.
Each open Watch holds a handler thread, and health needs no token, so a server keeps at most
`max_watches` open at once; one more is RESOURCE_EXHAUSTED `HEALTH_WATCH_LIMIT` (poll Check
instead, as probes do).
"""

from __future__ import annotations

import queue
import threading

from grpc_health.v1 import health

from fruitmap import errors
from fruitmap.rpc.status import to_rpc_status

_END = None  # what grpc_health sends a Watch's callback when the call closes


class EndingHealthServicer(health.HealthServicer):
    """grpc_health's servicer (Check, set, enter_graceful_shutdown) with endable Watches."""

    def __init__(self, max_watches: int = 2):
        # Blocking Watch: its stream is the generator below (gRPC's non-blocking callback
        # mode has no way for the servicer to end the call later).
        super().__init__(experimental_non_blocking=False)
        self.max_watches = max_watches
        self._watch_lock = threading.Lock()
        self._watches: set[queue.SimpleQueue] = set()
        self._ended = False

    def Watch(self, request, context, send_response_callback=None):
        updates: queue.SimpleQueue = queue.SimpleQueue()
        with self._watch_lock:
            full = len(self._watches) >= self.max_watches
            if not full:
                self._watches.add(updates)
            ended = self._ended
        if full:
            context.abort_with_status(to_rpc_status(_too_many_watches(self.max_watches)))
        # The parent sends the current status, then each change and _END at the call's close.
        super().Watch(request, context, send_response_callback=updates.put)
        if ended:
            updates.put(_END)
        return self._stream(updates)

    def _stream(self, updates: queue.SimpleQueue):
        try:
            while (response := updates.get()) is not _END:
                yield response
        finally:
            with self._watch_lock:
                self._watches.discard(updates)

    def end_watches(self) -> None:
        """Ends every Watch stream, now and from now on, after the statuses already sent."""
        with self._watch_lock:
            self._ended = True
            watches = list(self._watches)
        for updates in watches:
            updates.put(_END)


def _too_many_watches(limit: int) -> errors.ResourceExhaustedError:
    return errors.ResourceExhaustedError(
        f"this server keeps at most {limit} health Watch streams open; poll Check instead",
        reason="HEALTH_WATCH_LIMIT",
    )
