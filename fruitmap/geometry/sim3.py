"""Sim(3): similarity transforms x -> s R x + t as 4x4 matrices, and their Lie algebra sim(3).

A tangent vector is xi = (rho, omega, sigma) in R^7: translation part rho (3), rotation omega
(3, axis-angle, radians) and log-scale sigma. `exp(xi)` = [[e^sigma R(omega), W rho], [0, 1]]
with W = int_0^1 e^(sigma tau) R(tau omega) dtau (Strasdat, "Local accuracy and global
consistency for efficient visual SLAM", PhD thesis 2012, Sec. 6.1.1, closed form there).

Perturbations are LEFT-multiplicative: T <- exp(delta) T. For a point x' = T x this gives
d(exp(delta) x')/d(delta) at delta = 0 equal to [I | -[x']x | x'] (`point_jacobian`), the
derivative the paper uses for its T_ow update (Sec. III-C).
"""

from __future__ import annotations

import math

import numpy as np

from fruitmap.geometry import so3

_SMALL_ANGLE = 1e-3
_SERIES_SIGMA = 2.0
_SERIES_TERMS = 30


def _moments(sigma: float, k_max: int) -> np.ndarray:
    """f_k = int_0^1 e^(sigma tau) tau^k dtau for k = 0..k_max, accurate for every sigma."""
    if abs(sigma) <= _SERIES_SIGMA:
        # Power series sum_n sigma^n / (n! (n + k + 1)): no cancellation near sigma = 0.
        n = np.arange(_SERIES_TERMS, dtype=np.float64)
        coefficients = sigma**n / np.array([math.factorial(int(i)) for i in n])
        return np.array([np.sum(coefficients / (n + k + 1.0)) for k in range(k_max + 1)])
    # Integration by parts, f_k = (e^sigma - k f_{k-1}) / sigma, is stable for |sigma| > k_max / 3.
    moments = [math.expm1(sigma) / sigma]
    for k in range(1, k_max + 1):
        moments.append((math.exp(sigma) - k * moments[-1]) / sigma)
    return np.array(moments)


def _w_coefficients(omega: np.ndarray, sigma: float) -> tuple[float, float, float]:
    """(a0, a1, a2) with W = a0 I + a1 [omega]x + a2 [omega]x^2."""
    theta2 = float(omega @ omega)
    theta = math.sqrt(theta2)
    if theta < _SMALL_ANGLE:
        f = _moments(sigma, 6)
        a1 = f[1] - theta2 * f[3] / 6.0 + theta2 * theta2 * f[5] / 120.0
        a2 = f[2] / 2.0 - theta2 * f[4] / 24.0 + theta2 * theta2 * f[6] / 720.0
        return float(f[0]), float(a1), float(a2)
    a0 = float(_moments(sigma, 0)[0])
    es = math.exp(sigma)
    denominator = sigma * sigma + theta2
    sin_t, cos_t = math.sin(theta), math.cos(theta)
    integral_sin = (es * (sigma * sin_t - theta * cos_t) + theta) / denominator
    integral_cos = (es * (sigma * cos_t + theta * sin_t) - sigma) / denominator
    return a0, integral_sin / theta, (a0 - integral_cos) / theta2


def w_matrix(omega: np.ndarray, sigma: float) -> np.ndarray:
    """The 3x3 matrix W(omega, sigma) that maps rho to the translation of exp(xi)."""
    omega = np.asarray(omega, dtype=np.float64)
    a0, a1, a2 = _w_coefficients(omega, float(sigma))
    S = so3.hat(omega)
    return a0 * np.eye(3) + a1 * S + a2 * (S @ S)


def exp(xi: np.ndarray) -> np.ndarray:
    """4x4 Sim(3) matrix of the tangent vector xi = (rho, omega, sigma)."""
    xi = np.asarray(xi, dtype=np.float64)
    if xi.shape != (7,):
        raise ValueError(f"xi must have shape (7,), got {xi.shape}")
    rho, omega, sigma = xi[:3], xi[3:6], float(xi[6])
    T = np.eye(4)
    T[:3, :3] = math.exp(sigma) * so3.exp(omega)
    T[:3, 3] = w_matrix(omega, sigma) @ rho
    return T


def log(T: np.ndarray) -> np.ndarray:
    """Tangent vector (rho, omega, sigma) of the Sim(3) matrix T (rotation angle <= pi)."""
    scale, R, t = split(T)
    omega = so3.log(R)
    sigma = math.log(scale)
    rho = np.linalg.solve(w_matrix(omega, sigma), t)
    return np.concatenate([rho, omega, [sigma]])


def from_parts(scale: float, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """[[scale R, t], [0, 1]]."""
    T = np.eye(4)
    T[:3, :3] = float(scale) * np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def _checked(T: np.ndarray) -> tuple[np.ndarray, float]:
    """(T as float64, det of its rotation block); ValueError unless a 4x4 with det > 0."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T must be 4x4, got {T.shape}")
    determinant = float(np.linalg.det(T[:3, :3]))
    if not determinant > 0.0:
        raise ValueError("the rotation block of a Sim(3) matrix must have a positive determinant")
    return T, determinant


def split(T: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(scale, R, t) of a Sim(3) matrix; R is re-projected onto SO(3)."""
    T, determinant = _checked(T)
    scale = determinant ** (1.0 / 3.0)
    return scale, so3.project(T[:3, :3] / scale), T[:3, 3].copy()


def inverse(T: np.ndarray) -> np.ndarray:
    """T^-1 = [[R^T / s, -R^T t / s], [0, 1]], computed as A^T / s^2 with A = s R.

    No re-projection onto SO(3) (an SVD): the solver inverts poses hundreds of times per fit,
    and A^T / s^2 is exact for any scaled rotation.
    """
    T, determinant = _checked(T)
    A_inverse = T[:3, :3].T / determinant ** (2.0 / 3.0)
    out = np.eye(4)
    out[:3, :3] = A_inverse
    out[:3, 3] = -(A_inverse @ T[:3, 3])
    return out


def act(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """T applied to points (N, 3)."""
    T = np.asarray(T, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def point_jacobian(points: np.ndarray) -> np.ndarray:
    """d(exp(delta) x)/d(delta) at delta = 0 for each x (N, 3): (N, 3, 7) = [I | -[x]x | x]."""
    x = np.asarray(points, dtype=np.float64)
    n = x.shape[0]
    J = np.zeros((n, 3, 7))
    J[:, [0, 1, 2], [0, 1, 2]] = 1.0
    # -[x]x columns: d(omega x x)/d(omega) = -[x]x
    J[:, 0, 4], J[:, 0, 5] = x[:, 2], -x[:, 1]
    J[:, 1, 3], J[:, 1, 5] = -x[:, 2], x[:, 0]
    J[:, 2, 3], J[:, 2, 4] = x[:, 1], -x[:, 0]
    J[:, :, 6] = x
    return J


def pose_gradient_rows(points: np.ndarray, gradients: np.ndarray) -> np.ndarray:
    """Rows g^T [I | -[x]x | x] = (g, x cross g, g . x) for gradients g of a scalar at x: (N, 7).

    Cheaper than `point_jacobian` when only a scalar function of the point is differentiated.
    """
    x = np.asarray(points, dtype=np.float64)
    g = np.asarray(gradients, dtype=np.float64)
    return np.concatenate([g, np.cross(x, g), np.sum(g * x, axis=1, keepdims=True)], axis=1)
