"""Several Levenberg-Marquardt fits of one completion run in lock-step, decoded together.

The restarts and the rotation hypotheses fit the same problem from several starts. Run one
after the other, each fit's sphere tracing makes a dozen small decoder calls per evaluation
(a few hundred points each). Here every fit is a `lm.solve_steps` generator; at each round
the driver collects the pending requests of all fits: the evaluations are traced together,
one decoder call per tracing step for every fit's rays at once (each point with its own fit's
latent: SdfDecoder.bind with several latents), and the linearisations are one Jacobian call.
Each fit keeps its own state, damping and stopping, and its own copy of the residual blocks
(their ray samples follow its own centre), so the results are those of the fits run one by
one up to the decoder's float rounding in a differently sized batch. On a 2-core CPU this
halves the calls but saves only 0-7 % of the time: the decoder's per-point arithmetic, not
its per-call cost, is what a fit pays for there (decision 033).
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np

from fruitmap.completer import lm
from fruitmap.completer.decoding import BoundSdfs
from fruitmap.completer.problem import CompletionProblem, Linearisation
from fruitmap.completer.residual_block import FitState

_NO_POINTS = np.zeros((0, 3))


def copies(problem: CompletionProblem, count: int) -> list[CompletionProblem]:
    """`count` problems with the same terms, rays and points as `problem`, each with its own
    per-fit state (ray samples, last evaluation)."""
    return [
        CompletionProblem(
            problem.decoder,
            [copy.copy(block) for block in problem.blocks],
            step_tolerances=problem.step_tolerances,
            admissible=problem._admissible,
        )
        for _ in range(count)
    ]


def solve_together(
    problems: list[CompletionProblem],
    states: list[FitState],
    settings: lm.LmSettings,
    stop_check: Callable[[], None] | None = None,
    stop_when: Callable[[FitState, float], bool] | None = None,
) -> list[lm.LmResult]:
    """`lm.solve(problems[i], states[i], settings, stop_check, stop_when)` for every i, in
    lock-step.

    The problems must share one decoder and must not share blocks (`copies`)."""
    solves = [
        lm.solve_steps(p, s, settings, stop_check, stop_when)
        for p, s in zip(problems, states, strict=True)
    ]
    results: list[lm.LmResult | None] = [None] * len(solves)
    pending: dict[int, lm.Evaluate | lm.Linearise] = {}

    def advance(index: int, answer) -> None:
        try:
            pending[index] = solves[index].send(answer)
        except StopIteration as done:
            pending.pop(index, None)
            results[index] = done.value

    for index in range(len(solves)):
        advance(index, None)
    while pending:
        evaluations = [i for i, r in pending.items() if isinstance(r, lm.Evaluate)]
        linearisations = [i for i, r in pending.items() if isinstance(r, lm.Linearise)]
        answers: dict[int, Linearisation] = {}
        if evaluations:
            evaluated = _evaluate_together(
                [problems[i] for i in evaluations], [pending[i].state for i in evaluations]
            )
            answers.update(zip(evaluations, evaluated, strict=True))
        if linearisations:
            linearised = _linearise_together(
                [problems[i] for i in linearisations],
                [pending[i].evaluation for i in linearisations],
            )
            answers.update(zip(linearisations, linearised, strict=True))
        for index, answer in answers.items():
            advance(index, answer)
    return results  # type: ignore[return-value]


def _evaluate_together(
    problems: list[CompletionProblem], states: list[FitState]
) -> list[Linearisation]:
    """Each problem's `evaluate(state)`, every decoder request of a round in one call."""
    bound = BoundSdfs(problems[0].decoder, [state.latent for state in states])
    steps = [problem.evaluate_steps(state) for problem, state in zip(problems, states, strict=True)]
    requests: list = [None] * len(steps)
    done: list[Linearisation | None] = [None] * len(steps)
    answers: list = [None] * len(steps)
    waiting = set(range(len(steps)))
    while waiting:
        for index in list(waiting):
            try:
                requests[index] = steps[index].send(answers[index])
            except StopIteration as finished:
                done[index] = finished.value
                waiting.discard(index)
        if not waiting:
            break
        parts = [requests[i] if i in waiting else _NO_POINTS for i in range(len(steps))]
        values = bound.values(parts)
        answers = [values[i] if i in waiting else None for i in range(len(steps))]
    return done  # type: ignore[return-value]


def _linearise_together(
    problems: list[CompletionProblem], evaluations: list[Linearisation]
) -> list[Linearisation]:
    """Each problem's `linearise(evaluation)`, all Jacobians in one decoder call."""
    bound = BoundSdfs(problems[0].decoder, [lin.state.latent for lin in evaluations])
    queries = [
        problem.jacobian_queries(lin) for problem, lin in zip(problems, evaluations, strict=True)
    ]
    samples = bound.samples(queries)
    return [
        problem.with_jacobians(lin, part)
        for problem, lin, part in zip(problems, evaluations, samples, strict=True)
    ]
