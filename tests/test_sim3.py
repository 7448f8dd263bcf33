"""Sim(3) and SO(3): exp/log round trips near 0 and pi, W against quadrature, point Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from fruitmap.geometry import sim3, so3

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def _xis() -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    cases = [np.zeros(7), rng.normal(size=7), np.r_[rng.normal(size=3), 0.5 * axis, -0.7]]
    for angle in (1e-12, 1e-8, 1e-5, 9.9e-4, 1.1e-3, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-10):
        for sigma in (0.0, 1e-9, 0.3, -2.5, 3.0):
            cases.append(np.r_[rng.normal(size=3), angle * axis, sigma])
    return cases


@pytest.mark.parametrize("xi", _xis())
def test_exp_log_round_trip(xi: np.ndarray) -> None:
    T = sim3.exp(xi)
    np.testing.assert_allclose(sim3.log(T), xi, atol=1e-9 * max(1.0, np.linalg.norm(xi)))
    np.testing.assert_allclose(sim3.exp(sim3.log(T)), T, atol=1e-12 * np.abs(T).max() + 1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.5, np.pi - 1e-4, np.pi - 1e-8, np.pi])
def test_so3_log_round_trip_near_zero_and_pi(angle: float) -> None:
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R = so3.exp(angle * axis)
    omega = so3.log(R)
    np.testing.assert_allclose(so3.exp(omega), R, atol=1e-12)
    assert abs(np.linalg.norm(omega) - angle) < 1e-9
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)


def test_w_matrix_matches_quadrature() -> None:
    rng = np.random.default_rng(1)
    for omega, sigma in [
        (0.7 * rng.normal(size=3), 0.4),
        (1e-4 * rng.normal(size=3), -0.8),
        (rng.normal(size=3), 2.5),
    ]:
        taus = np.linspace(0.0, 1.0, 4001)
        integrand = [np.exp(sigma * t) * so3.exp(t * omega) for t in taus]
        W = np.trapezoid(integrand, taus, axis=0)
        np.testing.assert_allclose(sim3.w_matrix(omega, sigma), W, atol=1e-7)


def test_compose_inverse_act() -> None:
    rng = np.random.default_rng(2)
    A, B = sim3.exp(rng.normal(size=7)), sim3.exp(rng.normal(size=7))
    x = rng.normal(size=(5, 3))
    np.testing.assert_allclose(sim3.act(A @ B, x), sim3.act(A, sim3.act(B, x)), atol=1e-10)
    np.testing.assert_allclose(sim3.inverse(A) @ A, np.eye(4), atol=1e-10)
    scale, _R, t = sim3.split(sim3.from_parts(1.7, so3.exp([0.1, 0.2, 0.3]), [1, 2, 3]))
    assert abs(scale - 1.7) < 1e-12 and np.allclose(t, [1, 2, 3])


def test_point_jacobian_is_the_left_perturbation_derivative() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(4, 3))
    J = sim3.point_jacobian(x)
    eps = 1e-6
    for i in range(7):
        d = np.zeros(7)
        d[i] = eps
        numeric = (sim3.act(sim3.exp(d), x) - sim3.act(sim3.exp(-d), x)) / (2 * eps)
        np.testing.assert_allclose(J[:, :, i], numeric, atol=1e-8)
    g = rng.normal(size=(4, 3))
    np.testing.assert_allclose(
        sim3.pose_gradient_rows(x, g), np.einsum("ni,nij->nj", g, J), atol=1e-12
    )


def test_bad_input_is_rejected() -> None:
    with pytest.raises(ValueError):
        sim3.exp(np.zeros(6))
    with pytest.raises(ValueError):
        sim3.split(np.diag([-1.0, 1.0, 1.0, 1.0]))
