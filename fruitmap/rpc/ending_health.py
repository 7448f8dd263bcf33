"""grpc.health.v1 whose Watch streams a stopping server can end.

grpc_health's HealthServicer keeps a Watch open until the client leaves: at shutdown the
server waits the whole grace period for it, then cancels it. `end_watches` ends every open
Watch (and any opened later) after the statuses it was sent, NOT_SERVING among them once
`enter_graceful_shutdown` ran: the client sees the server going and an OK end of the stream.
"""

from __future__ import annotations

import queue
import threading

from grpc_health.v1 import health

_END = None  # what grpc_health sends a Watch's callback when the call closes


class EndingHealthServicer(health.HealthServicer):
    """grpc_health's servicer (Check, set, enter_graceful_shutdown) with endable Watches."""

    def __init__(self):
        # Blocking Watch: its stream is the generator below (gRPC's non-blocking callback
        # mode has no way for the servicer to end the call later).
        super().__init__(experimental_non_blocking=False)
        self._watch_lock = threading.Lock()
        self._watches: set[queue.SimpleQueue] = set()
        self._ended = False

    def Watch(self, request, context, send_response_callback=None):
        updates: queue.SimpleQueue = queue.SimpleQueue()
        with self._watch_lock:
            self._watches.add(updates)
            ended = self._ended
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
