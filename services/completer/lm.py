"""Levenberg-Marquardt over a problem of weighted, optionally robust, residual rows.

Step (paper Eq. 13): (H + lambda diag(H)) dx = -g with H = J^T P J, g = J^T P r, where P holds
the term weights times the Huber (IRLS) weights w_h = min(1, tau / |r|) (paper Eq. 14).
Unlike the reference implementation (fixed lambda, every step taken), a step is accepted only
when it lowers the robust cost, and lambda adapts to the gain ratio between the actual and the
predicted decrease (Nielsen's rule; Madsen, Nielsen, Tingleff, "Methods for non-linear least
squares problems", 2004, Sec. 3.2). Convergence: small gradient, small step, or small relative
decrease of the cost; an iteration cap; a caller's stop check between iterations. A problem may
bound its parameters with `admissible(state)`: a step outside is rejected like a cost increase.
A caller may also end a fit early with `stop_when(state, cost)`, checked after each accepted step
with the cost the fit would report there: a refit that has reached a known minimum ends JOINED
(refit_join.py).
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from fruitmap.completer.steps import run_steps


class LmStatus(enum.Enum):
    CONVERGED_GRADIENT = "converged_gradient"
    CONVERGED_STEP = "converged_step"
    CONVERGED_COST = "converged_cost"
    NO_DESCENT = "no_descent"  # damping ran away: no step lowers the cost (a minimum)
    MAX_ITERATIONS = "max_iterations"
    JOINED = "joined"  # stop_when(state, cost) held: the fit reached a minimum the caller knows

    @property
    def converged(self) -> bool:
        return self not in (LmStatus.MAX_ITERATIONS, LmStatus.JOINED)


@dataclass
class LmSettings:
    initial_damping: float = 0.1
    max_iterations: int = 50
    huber_start_iteration: int = 2  # robust weights from this iteration on (reference: 2)
    gradient_tolerance: float = 1e-10  # on max |g|, in cost units per parameter unit
    relative_decrease_tolerance: float = 1e-3
    max_damping: float = 1e8


@dataclass
class LmResult:
    state: Any
    status: LmStatus
    iterations: int
    accepted_steps: int
    cost: float
    term_costs: dict[str, float]
    cost_history: list[float] = field(default_factory=list)
    damping_history: list[float] = field(default_factory=list)
    evaluations: int = 0


class LmProblem(Protocol):
    def evaluate(self, state: Any) -> Any: ...
    def linearise(self, evaluation: Any) -> Any: ...
    def retract(self, state: Any, delta: np.ndarray) -> Any: ...
    def refresh(self, state: Any) -> bool: ...
    def step_is_small(self, before: Any, after: Any) -> bool: ...


def huber_cost(residuals: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """rho(r): r^2 inside |r| <= tau, 2 tau |r| - tau^2 outside (equal to r^2 at the seam)."""
    a = np.abs(residuals)
    tau = np.broadcast_to(tau, a.shape)
    cost = residuals * residuals
    outside = a > tau  # never true for tau = inf
    cost[outside] = 2.0 * tau[outside] * a[outside] - tau[outside] ** 2
    return cost


def huber_weights(residuals: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """IRLS weights rho'(r) / (2 r) = min(1, tau / |r|)."""
    a = np.abs(residuals)
    return np.where(a <= tau, 1.0, tau / np.maximum(a, 1e-300))


def _cost(linearisation: Any, valid: np.ndarray, robust: bool) -> tuple[float, dict[str, float]]:
    """Cost sum(valid * w * rho(r)) over the rows of `valid` (a row set fixed by the caller)."""
    per_term: dict[str, float] = {}
    start = 0
    for term in linearisation.terms:
        m = len(term.residuals)
        keep = valid[start : start + m]
        tau = term.huber if robust else np.inf
        rho = huber_cost(term.residuals, np.full(m, tau))
        per_term[term.name] = per_term.get(term.name, 0.0) + float(
            np.sum(term.weights[keep] * rho[keep])
        )
        start += m
    return sum(per_term.values()), per_term


def _final_costs(lin: Any, iteration: int, settings: LmSettings) -> tuple[float, dict[str, float]]:
    """The cost a fit ending at `lin` reports: over the rows that evaluation keeps, robust from
    the settings' Huber iteration on."""
    valid = np.concatenate([term.valid for term in lin.terms])
    return _cost(lin, valid, iteration >= settings.huber_start_iteration)


@dataclass(frozen=True)
class Evaluate:
    """A request of `solve_steps`: the problem's evaluation at `state` (residuals only)."""

    state: Any


@dataclass(frozen=True)
class Linearise:
    """A request of `solve_steps`: the problem's linearisation of its latest evaluation."""

    evaluation: Any


SolveSteps = Generator["Evaluate | Linearise", Any, LmResult]


def solve(
    problem: LmProblem,
    initial_state: Any,
    settings: LmSettings,
    stop_check: Callable[[], None] | None = None,
    stop_when: Callable[[Any, float], bool] | None = None,
) -> LmResult:
    """Minimise the problem's robust weighted least-squares cost from `initial_state`."""

    def answer(request: Evaluate | Linearise) -> Any:
        if isinstance(request, Evaluate):
            return problem.evaluate(request.state)
        return problem.linearise(request.evaluation)

    return run_steps(solve_steps(problem, initial_state, settings, stop_check, stop_when), answer)


def solve_steps(
    problem: LmProblem,
    initial_state: Any,
    settings: LmSettings,
    stop_check: Callable[[], None] | None = None,
    stop_when: Callable[[Any, float], bool] | None = None,
) -> SolveSteps:
    """`solve` as a generator: it yields each evaluation and linearisation it needs and receives
    the problem's answer, so that a caller can answer several solves' requests together
    (fruitmap.completer.lockstep). Everything else calls the problem directly."""
    state = initial_state
    problem.refresh(state)
    lin = yield Linearise((yield Evaluate(state)))
    evaluations = 1
    damping = settings.initial_damping
    nu = 2.0
    history: list[float] = []
    damping_history: list[float] = []
    status = LmStatus.MAX_ITERATIONS
    accepted = 0
    iteration = 0
    stalls = 0
    assembled: tuple[Any, bool] | None = None  # the linearisation and Huber flag of H, g
    while iteration < settings.max_iterations:
        if stop_check is not None:
            stop_check()
        robust = iteration >= settings.huber_start_iteration
        # After a rejected step only the damping changes: H and g are still those of `lin`.
        if assembled is None or assembled[0] is not lin or assembled[1] != robust:
            assembled = (lin, robust)
            r, J, w, tau, valid = lin.stacked()
            cost, _ = _cost(lin, valid, robust)
            p = np.where(valid, w, 0.0) * (huber_weights(r, tau) if robust else 1.0)
            H = J.T @ (p[:, None] * J)
            g = J.T @ (p * r)
        if not history or history[-1] != cost:
            history.append(cost)
            # Each linearisation may drop or keep different rows (occlusion) and re-weight them,
            # so a step that lowers the cost of the old rows can leave the new cost where it
            # was: two fresh linearisations in a row without a relative gain mean a plateau.
            if len(history) >= 2:
                gained = history[-1] < (1.0 - settings.relative_decrease_tolerance) * min(
                    history[:-1]
                )
                stalls = 0 if gained else stalls + 1
                if stalls >= 2:
                    status = LmStatus.CONVERGED_COST
                    break
        if np.max(np.abs(g)) <= settings.gradient_tolerance:
            status = LmStatus.CONVERGED_GRADIENT
            break
        diagonal = np.diag(H).copy()
        # Floor for parameters no row sees (e.g. a latent dimension at zero Jacobian).
        diagonal = np.maximum(diagonal, 1e-12 * max(float(diagonal.max()), 1e-300))
        try:
            delta = np.linalg.solve(H + damping * np.diag(diagonal), -g)
        except np.linalg.LinAlgError:
            delta = None
        iteration += 1
        damping_history.append(damping)
        solved = delta is not None and bool(np.all(np.isfinite(delta)))
        candidate = problem.retract(state, delta) if solved else None
        admissible = getattr(problem, "admissible", None)
        if candidate is not None and (admissible is None or admissible(candidate)):
            candidate_lin = yield Evaluate(candidate)
            evaluations += 1
            candidate_cost, _ = _cost(candidate_lin, valid, robust)
            # Predicted decrease of the quadratic model of cost/2 (Madsen et al., Eq. 3.10).
            predicted = -float(delta @ g) - 0.5 * float(delta @ H @ delta)
            actual = 0.5 * (cost - candidate_cost)
            if actual > 0.0 and predicted > 0.0:
                gain = actual / predicted
                damping *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
                nu = 2.0
                accepted += 1
                previous_state = state
                state = candidate
                if problem.refresh(state):
                    candidate_lin = yield Evaluate(state)
                    evaluations += 1
                lin = candidate_lin
                if actual <= 0.5 * settings.relative_decrease_tolerance * cost:
                    status = LmStatus.CONVERGED_COST
                    break
                if problem.step_is_small(previous_state, state):
                    status = LmStatus.CONVERGED_STEP
                    break
                if stop_when is not None and stop_when(
                    state, _final_costs(lin, iteration, settings)[0]
                ):
                    status = LmStatus.JOINED
                    break
                if iteration < settings.max_iterations:
                    lin = yield Linearise(lin)
                continue
        # Rejected: no finite step (a singular system), a step outside the admissible region (a
        # bound on the parameters, e.g. a plausible scale), or no decrease. Damp more; damping
        # that runs away means no step lowers the cost (a singular system is retried instead).
        damping *= nu
        nu *= 2.0
        if solved and damping > settings.max_damping:
            status = LmStatus.NO_DESCENT
            break
    cost, term_costs = _final_costs(lin, iteration, settings)
    if not history or history[-1] != cost:
        history.append(cost)
    return LmResult(
        state=state,
        status=status,
        iterations=iteration,
        accepted_steps=accepted,
        cost=cost,
        term_costs=term_costs,
        cost_history=history,
        damping_history=damping_history,
        evaluations=evaluations,
    )
