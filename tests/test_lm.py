"""Levenberg-Marquardt solver: convergence, Huber robustness, accept/reject, stop check."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fruitmap.completer import lm
from fruitmap.completer.problem import Linearisation
from fruitmap.completer.residual_block import TermRows
from fruitmap.errors import CancelledError, DeadlineExceededError

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


class ExponentialFit:
    """Residuals a exp(b t) - y, a small non-linear least-squares problem with known optimum."""

    def __init__(self, t: np.ndarray, y: np.ndarray, huber: float = np.inf):
        self.t, self.y, self.huber = t, y, huber
        self.evaluations = 0

    def evaluate(self, x: np.ndarray) -> Linearisation:
        self.evaluations += 1
        a, b = x
        e = np.exp(b * self.t)
        J = np.stack([e, a * self.t * e], axis=1)
        rows = TermRows(
            "fit", a * e - self.y, J, np.ones(len(self.t)), self.huber, np.ones(len(self.t), bool)
        )
        return Linearisation(x, [rows], decoded_points=0)

    def linearise(self, lin: Linearisation) -> Linearisation:
        return lin

    def retract(self, x: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return x + delta

    def refresh(self, x: np.ndarray) -> bool:
        return False

    def step_is_small(self, before: np.ndarray, after: np.ndarray) -> bool:
        return bool(np.max(np.abs(after - before)) < 1e-10)


def _data(outliers: bool = False):
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 2.0, 60)
    y = 2.0 * np.exp(-1.3 * t) + 0.001 * rng.normal(size=t.shape)
    if outliers:
        y[::10] += 3.0
    return t, y


def test_converges_to_the_least_squares_optimum_from_far() -> None:
    t, y = _data()
    result = lm.solve(ExponentialFit(t, y), np.array([0.5, 0.5]), lm.LmSettings(max_iterations=100))
    assert result.status.converged
    np.testing.assert_allclose(result.state, [2.0, -1.3], atol=5e-3)
    # Accepted steps never raise the cost.
    history = result.cost_history
    assert all(b <= a + 1e-15 for a, b in itertools.pairwise(history))


def test_rejected_steps_raise_the_damping() -> None:
    t, y = _data()
    # A huge first step from a tiny damping overshoots: it must be rejected, not taken.
    result = lm.solve(
        ExponentialFit(t, y),
        np.array([0.1, 3.0]),
        lm.LmSettings(initial_damping=1e-9, max_iterations=100),
    )
    assert result.accepted_steps < result.iterations
    assert result.status.converged
    np.testing.assert_allclose(result.state, [2.0, -1.3], atol=5e-3)


def test_huber_resists_outliers() -> None:
    t, y = _data(outliers=True)
    plain = lm.solve(ExponentialFit(t, y), np.array([1.0, -1.0]), lm.LmSettings(max_iterations=100))
    robust = lm.solve(
        ExponentialFit(t, y, huber=0.01),
        np.array([1.0, -1.0]),
        lm.LmSettings(max_iterations=100, huber_start_iteration=0),
    )
    error_plain = np.abs(plain.state - [2.0, -1.3]).max()
    error_robust = np.abs(robust.state - [2.0, -1.3]).max()
    assert error_robust < 0.05 < error_plain


def test_huber_cost_and_weights() -> None:
    r = np.array([-3.0, -0.5, 0.0, 0.5, 3.0])
    tau = np.full(5, 1.0)
    np.testing.assert_allclose(lm.huber_cost(r, tau), [5.0, 0.25, 0.0, 0.25, 5.0])
    np.testing.assert_allclose(lm.huber_weights(r, tau), [1 / 3, 1, 1, 1, 1 / 3])


def test_iteration_cap_is_reported() -> None:
    t, y = _data()
    result = lm.solve(ExponentialFit(t, y), np.array([0.5, 0.5]), lm.LmSettings(max_iterations=2))
    assert result.iterations == 2
    assert result.status is lm.LmStatus.MAX_ITERATIONS
    assert not result.status.converged


@pytest.mark.parametrize("error", [DeadlineExceededError, CancelledError])
def test_stop_check_stops_within_one_iteration(error: type) -> None:
    t, y = _data()
    problem = ExponentialFit(t, y)
    calls = []

    def stop_check() -> None:
        calls.append(problem.evaluations)
        if len(calls) == 3:
            raise error("stop", reason="TEST")

    with pytest.raises(error):
        lm.solve(problem, np.array([0.5, 0.5]), lm.LmSettings(max_iterations=100), stop_check)
    # Checked before every iteration: the third check comes after two iterations' evaluations.
    assert calls == [1, 2, 3]


def test_steps_outside_the_admissible_region_are_rejected() -> None:
    t, y = _data()

    class Bounded(ExponentialFit):
        def admissible(self, x: np.ndarray) -> bool:
            return bool(x[0] <= 1.5)

    result = lm.solve(Bounded(t, y), np.array([0.5, 0.5]), lm.LmSettings(max_iterations=100))
    assert result.state[0] <= 1.5
    assert result.status.converged
