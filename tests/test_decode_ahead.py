"""Frames decoded ahead on threads: in order, bounded, errors where they belong."""

from __future__ import annotations

import random
import threading
import time

import pytest

from fruitmap.mapper.decode_ahead import decoded_in_order


def test_results_come_in_the_items_order_whatever_each_decode_takes():
    rng = random.Random(0)
    delays = [rng.uniform(0.0, 0.004) for _ in range(60)]

    def decode(index):
        time.sleep(delays[index])
        return index * 10

    assert list(decoded_in_order(range(60), decode, threads=3, lookahead=4)) == [
        i * 10 for i in range(60)
    ]


def test_no_more_than_lookahead_items_are_pulled_ahead_of_the_consumer():
    pulled = []

    def items():
        for index in range(20):
            pulled.append(index)
            yield index

    stream = decoded_in_order(items(), lambda i: i, threads=2, lookahead=3)
    for consumed, value in enumerate(stream):
        time.sleep(0.01)  # a slow consumer: the reader would run ahead if it could
        # pulled so far: what was yielded, plus at most `lookahead` waiting
        assert len(pulled) <= consumed + 1 + 3
        assert value == consumed
    assert pulled == list(range(20))


def test_a_decode_error_is_raised_at_its_item_after_the_ones_before():
    def decode(index):
        if index == 5:
            raise ValueError("frame 5 is bad")
        return index

    got = []
    with pytest.raises(ValueError, match="frame 5"):
        for value in decoded_in_order(range(10), decode):
            got.append(value)
    assert got == [0, 1, 2, 3, 4]


def test_an_error_of_the_items_iterator_is_raised_after_the_items_before_it():
    def items():
        yield from range(3)
        raise ConnectionError("stream broken")

    got = []
    with pytest.raises(ConnectionError, match="stream broken"):
        for value in decoded_in_order(items(), lambda i: i):
            got.append(value)
    assert got == [0, 1, 2]


def test_a_consumer_that_stops_early_stops_the_reader():
    def readers() -> set[threading.Thread]:
        return {t for t in threading.enumerate() if t.name == "frame-reader"}

    pulled = []

    def items():
        for index in range(1000):
            pulled.append(index)
            yield index

    before = readers()
    stream = decoded_in_order(items(), lambda i: i, lookahead=2)
    assert next(stream) == 0
    (reader,) = readers() - before
    deadline = time.monotonic() + 5
    while len(pulled) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)  # 0 and 1, then 2 in the slot 0 gave back: now every slot is taken
    time.sleep(0.2)  # the reader waits for a slot
    stream.close()
    reader.join(timeout=5)  # it notices within its 0.1 s poll and ends
    assert not reader.is_alive()
    assert len(pulled) == 3


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        list(decoded_in_order(range(3), lambda i: i, threads=0))
