"""Refits that reach the first fit's minimum stop there (completer/refit_join.py, decision 036):
the join rule, the solver's stop, and a real completion's spread refits."""

from __future__ import annotations

import numpy as np
import pytest
from completer_fixtures import sphere_input, train_tiny_prior

from fruitmap.completer import lm, lockstep, refit_join
from fruitmap.completer.residual_block import FitState
from fruitmap.completer.size_spread import COST_TOLERANCE
from fruitmap.geometry import sim3, so3

CENTRE = np.array([0.0, 0.1, 1.0])


def _state(tilt_deg=0.0, shift_m=0.0, scale=1.0) -> FitState:
    R = so3.exp([np.radians(tilt_deg), 0.0, 0.0])
    centre = CENTRE + np.array([shift_m, 0.0, 0.0])
    return FitState.at(sim3.from_parts(scale, R, centre), np.zeros(2))


def test_a_state_joins_only_within_every_tolerance():
    joins = refit_join.joins(_state(), first_cost=2.0)
    axis, centre, log_scale = (
        refit_join.JOIN_AXIS_DEG,
        refit_join.JOIN_CENTRE_M,
        refit_join.JOIN_LOG_SCALE,
    )
    near = _state(0.9 * axis, 0.9 * centre, np.exp(0.9 * log_scale))
    assert joins(near, 2.0) and joins(near, 1.0)
    assert joins(near, 0.99 * 2.0 * (1.0 + COST_TOLERANCE))
    assert not joins(near, 1.01 * 2.0 * (1.0 + COST_TOLERANCE))  # there, but not as good yet
    assert not joins(_state(1.1 * axis), 2.0)
    assert not joins(_state(shift_m=1.1 * centre), 2.0)
    assert not joins(_state(scale=np.exp(1.1 * log_scale)), 2.0)
    assert not joins(_state(scale=np.exp(-1.1 * log_scale)), 2.0)
    assert not joins(_state(180.0), 2.0)  # upside down: the same axis line, the other way


class _Quadratic:
    """Residuals x - target: LM walks towards the target in a few damped steps."""

    def __init__(self, target):
        self.target = np.asarray(target, dtype=float)

    def evaluate(self, x):
        from fruitmap.completer.problem import Linearisation
        from fruitmap.completer.residual_block import TermRows

        n = len(x)
        rows = TermRows("fit", x - self.target, np.eye(n), np.ones(n), np.inf, np.ones(n, bool))
        return Linearisation(x, [rows])

    def linearise(self, lin):
        return lin

    def retract(self, x, delta):
        return x + delta

    def refresh(self, x):
        return False

    def step_is_small(self, before, after):
        return bool(np.max(np.abs(after - before)) < 1e-12)


@pytest.mark.numeric
def test_the_solver_stops_joined_at_the_first_accepted_state_the_rule_takes():
    problem = _Quadratic([1.0, -2.0])
    settings = lm.LmSettings(initial_damping=10.0, max_iterations=50)
    start = np.array([10.0, 10.0])
    full = lm.solve(problem, start, settings)
    asked = []

    def near(x, cost):
        asked.append((x.copy(), cost))
        return bool(np.linalg.norm(x - problem.target) < 1.0)

    stopped = lm.solve(problem, start, settings, stop_when=near)
    assert full.status.converged and full.status is not lm.LmStatus.JOINED
    assert stopped.status is lm.LmStatus.JOINED and not stopped.status.converged
    assert stopped.iterations < full.iterations
    # Asked after every accepted step, with the cost the fit then reports; the last one said yes.
    np.testing.assert_array_equal(asked[-1][0], stopped.state)
    assert asked[-1][1] == pytest.approx(stopped.cost)
    assert all(np.linalg.norm(x - problem.target) >= 1.0 for x, _ in asked[:-1])


# ---------------------------------------------------------------- in a completion


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    return train_tiny_prior(tmp_path_factory.mktemp("prior") / "strawberry.pt")


def _recorded(monkeypatch) -> list:
    runs = []
    solve_together = lockstep.solve_together

    def recording(problems, states, settings, stop_check=None, stop_when=None):
        results = solve_together(problems, states, settings, stop_check, stop_when)
        runs.append((stop_when, results))
        return results

    monkeypatch.setattr(lockstep, "solve_together", recording)
    return runs


@pytest.mark.numeric
def test_the_spread_refits_that_reach_the_first_fit_stop_there(prior, monkeypatch):
    from fruitmap.completer.pipeline import complete

    runs = _recorded(monkeypatch)
    inp = sphere_input(
        restart_below_coverage=0.0,
        spread_below_coverage=1.0,
        restart_rotations=3,
        max_iterations=20,
    )
    monkeypatch.setattr(refit_join, "JOIN_REFITS", False)
    unjoined = complete(inp, prior)
    monkeypatch.setattr(refit_join, "JOIN_REFITS", True)
    joined = complete(inp, prior)
    (off, every), (rule, stopped) = runs[-2], runs[-1]
    assert off is None and rule is not None
    assert all(fit.status is not lm.LmStatus.JOINED for fit in every)
    # The upright refit starts where the first fit started and follows it into its basin.
    assert any(fit.status is lm.LmStatus.JOINED for fit in stopped)
    for fit in stopped:
        if fit.status is lm.LmStatus.JOINED:
            assert rule(fit.state, fit.cost)
    # Measuring the spread keeps the first fit, joined refits or not.
    np.testing.assert_array_equal(joined.T_world_object, unjoined.T_world_object)
    np.testing.assert_array_equal(joined.vertices_world, unjoined.vertices_world)
    assert joined.pose_spread is not None and unjoined.pose_spread is not None


@pytest.mark.numeric
def test_the_restarts_of_a_mostly_unseen_fruit_run_every_refit_to_its_stop(prior, monkeypatch):
    from fruitmap.completer.pipeline import complete

    runs = _recorded(monkeypatch)
    inp = sphere_input(restart_below_coverage=1.0, restart_rotations=3, max_iterations=20)
    result = complete(inp, prior)
    assert "refitted from 3 rotations" in result.status_message
    rule, fits = runs[-1]  # the refits come last, after the rotation hypotheses
    assert len(fits) == 3
    assert rule is None and all(fit.status is not lm.LmStatus.JOINED for fit in fits)
