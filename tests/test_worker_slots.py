"""A full worker's retry hints: the soonest end of a running completion, plus the queue ahead."""

from __future__ import annotations

import pytest

from fruitmap.completer.worker_slots import MIN_RETRY_S, WorkerSlots
from fruitmap.errors import ResourceExhaustedError


class _Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _hint(slots: WorkerSlots, request_id: str) -> float:
    with pytest.raises(ResourceExhaustedError) as caught:
        slots.acquire(request_id)
    assert caught.value.reason == "WORKER_BUSY"
    return caught.value.retry_after_s


def test_callers_refused_one_after_another_are_spaced_by_a_typical_completion():
    clock = _Clock()
    slots = WorkerSlots(1, clock=clock)
    slots.typical_s = 0.4
    slots.acquire("running")
    hints = [_hint(slots, f"caller-{i}") for i in range(5)]
    assert hints == pytest.approx([0.4, 0.8, 1.2, 1.6, 2.0])
    assert slots.waiting == 5


def test_a_caller_keeps_its_place_when_it_asks_again():
    clock = _Clock()
    slots = WorkerSlots(2, clock=clock)
    slots.typical_s = 1.0
    slots.acquire("a")
    slots.acquire("b")
    first = [_hint(slots, name) for name in ("x", "y", "z")]
    clock.now += 0.5  # the running completions are half done
    again = _hint(slots, "y")
    assert again == pytest.approx(first[1] - 0.5)  # same place in the queue, half a fit sooner


def test_a_caller_that_got_a_slot_or_gave_up_leaves_the_queue():
    clock = _Clock()
    slots = WorkerSlots(1, clock=clock, forget_after_s=1.0)
    slots.typical_s = 0.5
    token = slots.acquire("running")
    _hint(slots, "served-later")
    _hint(slots, "gives-up")
    slots.release(token, completed=True)
    slots.acquire("served-later")
    assert slots.waiting == 1
    clock.now += 0.5 + 0.5 + 1.0 + 0.01  # past its hint and the grace after it
    assert slots.waiting == 0


def test_the_hint_is_never_below_the_floor_even_for_an_overdue_completion():
    clock = _Clock()
    slots = WorkerSlots(1, clock=clock)
    slots.acquire("running")
    clock.now += 10 * slots.typical_s
    assert _hint(slots, "") == pytest.approx(MIN_RETRY_S)


def test_only_completed_requests_teach_the_typical_duration():
    clock = _Clock()
    slots = WorkerSlots(1, clock=clock)
    before = slots.typical_s
    token = slots.acquire()
    clock.now += 5.0
    slots.release(token, completed=False)
    assert slots.typical_s == before
    token = slots.acquire()
    clock.now += 2.0
    slots.release(token, completed=True)
    assert slots.typical_s == pytest.approx(2.0)  # the first completion replaces the guess
    token = slots.acquire()
    clock.now += 1.0
    slots.release(token, completed=True)
    assert 1.0 < slots.typical_s < 2.0  # later ones move an average


def test_callers_of_several_replicas_share_the_queue_among_them():
    clock = _Clock()
    one, two = WorkerSlots(1, clock=clock), WorkerSlots(1, clock=clock)
    for slots in (one, two):
        slots.typical_s = 0.4
        slots.acquire("running")
    alone = [_hint(one, f"caller-{i}") for i in range(4)]
    shared = []
    for i in range(4):
        with pytest.raises(ResourceExhaustedError) as caught:
            two.acquire(f"caller-{i}", replicas=2)
        shared.append(caught.value.retry_after_s)
    assert alone == pytest.approx([0.4, 0.8, 1.2, 1.6])
    assert shared == pytest.approx([0.4, 0.6, 0.8, 1.0])  # the others ahead served by two
