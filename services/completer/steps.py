"""Generators that ask for work: the solver's and the residual blocks' request protocol.

A fit's steps that need the decoder (or the problem) are written as generators that yield a
request and receive its answer (`lm.solve_steps`, `CompletionProblem.evaluate_steps`, the
blocks' `evaluate_steps`). `run_steps` answers one generator's requests one by one; the
lock-step driver (lockstep.py) answers several generators' requests together.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from typing import Any


def run_steps(steps: Generator[Any, Any, Any], answer: Callable[[Any], Any]) -> Any:
    """Answer each request of `steps` with `answer(request)`; return the generator's result."""
    reply = None
    while True:
        try:
            request = steps.send(reply)
        except StopIteration as done:
            return done.value
        reply = answer(request)
