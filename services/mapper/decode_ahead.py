"""Frames decoded ahead of integration on a small thread pool, handed out in their order.

A reader thread pulls the items: from a gRPC request stream, pulling is what receives the
next message (gRPC Python reads a message only when asked), so receiving, decoding and
integrating overlap. Two decode threads: decoding a 640x480 frame's PNGs (~13 ms in OpenCV,
which releases the GIL) costs more than integrating it (~12 ms), so on a machine with cores to
spare one decode thread would bound ingest; on 2 cores, where mapping keeps both busy, one and
two measured the same (docs/decisions/023-frames-decoded-ahead.md). What waits decoded or in
decoding is bounded by `lookahead` frames (about 2 MB each at 640x480): a producer faster than
the mapper is slowed by its stream's flow control, not buffered.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

Item = TypeVar("Item")
Decoded = TypeVar("Decoded")

DECODE_THREADS = 2
LOOKAHEAD = 3


class _End:
    """What the reader puts last: the end of the items, or the error that ended them."""

    def __init__(self, error: BaseException | None = None):
        self.error = error


def decoded_in_order(
    items: Iterable[Item],
    decode: Callable[[Item], Decoded],
    *,
    threads: int = DECODE_THREADS,
    lookahead: int = LOOKAHEAD,
) -> Iterator[Decoded]:
    """decode(item) of every item, in the items' order, at most `lookahead` pulled ahead.

    An exception of `decode`, or of the items' iterator, is raised where that item's result
    would have been yielded; nothing after it is yielded."""
    if threads < 1 or lookahead < 1:
        raise ValueError("threads and lookahead must be >= 1")
    iterator = iter(items)
    # A slot is taken before an item is pulled and given back once its result is yielded.
    slots = threading.Semaphore(lookahead)
    ready: queue.Queue[Future | _End] = queue.Queue()
    stopped = threading.Event()

    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="frame-decode") as pool:

        def read() -> None:
            try:
                while True:
                    while not slots.acquire(timeout=0.1):
                        if stopped.is_set():
                            return
                    if stopped.is_set():
                        return
                    item = next(iterator, _END_OF_ITEMS)
                    if item is _END_OF_ITEMS:
                        ready.put(_End())
                        return
                    ready.put(pool.submit(decode, item))
            except BaseException as error:  # handed to the consumer, which raises it
                ready.put(_End(error))

        reader = threading.Thread(target=read, name="frame-reader", daemon=True)
        reader.start()
        try:
            while True:
                entry = ready.get()
                if isinstance(entry, _End):
                    if entry.error is not None:
                        raise entry.error
                    return
                result = entry.result()
                slots.release()
                yield result
        finally:
            stopped.set()
            while True:  # drop what was decoded for nobody
                try:
                    entry = ready.get_nowait()
                except queue.Empty:
                    break
                if isinstance(entry, Future):
                    entry.cancel()


_END_OF_ITEMS = object()
