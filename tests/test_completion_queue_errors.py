"""Which failed completions the mapper's queue tries again."""

from __future__ import annotations

from fruitmap import errors
from fruitmap.mapper.management.completion_queue import is_transient


def test_a_busy_worker_or_an_unreachable_one_is_tried_again():
    busy = errors.ResourceExhaustedError("busy", retry_after_s=0.5, reason="WORKER_BUSY")
    assert is_transient(busy, attempt=50)
    assert is_transient(errors.UnavailableError("down", reason="NO_WORKER_REACHABLE"), 50)
    assert is_transient(errors.DeadlineExceededError("slow"), 50)


def test_a_request_over_a_limit_is_not():
    for reason in ("WORK_BUDGET_EXCEEDED", "MESSAGE_TOO_LARGE"):
        over = errors.ResourceExhaustedError("over a limit", reason=reason)
        assert not is_transient(over, attempt=1)
    assert not is_transient(errors.InvalidArgumentError("bad", reason="TOO_FEW_POINTS"), 1)
