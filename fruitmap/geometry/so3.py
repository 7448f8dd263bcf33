"""SO(3): hat, exp and log of rotations (axis-angle vectors in radians).

Formulas: Rodrigues' rotation formula and its inverse; near theta = 0 Taylor series, near
theta = pi the axis comes from the symmetric part R + R^T (Barfoot, "State Estimation for
Robotics", Sec. 7.1.3), because sin(theta) vanishes there.
"""

from __future__ import annotations

import numpy as np

_SMALL_ANGLE = 1e-4
_NEAR_PI = 1e-3


def hat(v: np.ndarray) -> np.ndarray:
    """The skew-symmetric matrix [v]x with [v]x @ u = v x u."""
    x, y, z = np.asarray(v, dtype=np.float64)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of `hat` (uses the antisymmetric part of S)."""
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def exp(omega: np.ndarray) -> np.ndarray:
    """Rotation matrix of the axis-angle vector `omega`."""
    omega = np.asarray(omega, dtype=np.float64)
    theta2 = float(omega @ omega)
    theta = np.sqrt(theta2)
    if theta < _SMALL_ANGLE:
        a = 1.0 - theta2 / 6.0
        b = 0.5 - theta2 / 24.0
    else:
        a = np.sin(theta) / theta
        b = (1.0 - np.cos(theta)) / theta2
    W = hat(omega)
    return np.eye(3) + a * W + b * (W @ W)


def log(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector (|omega| <= pi) of the rotation matrix `R`."""
    R = np.asarray(R, dtype=np.float64)
    axis_sin = vee(R)  # = sin(theta) * axis
    sin_theta = float(np.linalg.norm(axis_sin))
    cos_theta = 0.5 * (np.trace(R) - 1.0)
    theta = float(np.arctan2(sin_theta, cos_theta))
    if theta < _SMALL_ANGLE:
        # theta / sin(theta) ~ 1 + theta^2 / 6
        return axis_sin * (1.0 + theta * theta / 6.0)
    if np.pi - theta > _NEAR_PI:
        return axis_sin * (theta / sin_theta)
    # Near pi: (R + R^T)/2 - cos(theta) I = (1 - cos(theta)) n n^T; take its best column.
    B = 0.5 * (R + R.T) - cos_theta * np.eye(3)
    k = int(np.argmax(np.diag(B)))
    axis = B[:, k] / np.sqrt(max(B[k, k], 1e-300))
    axis /= np.linalg.norm(axis)
    if axis @ axis_sin < 0.0:
        axis = -axis
    return theta * axis


def project(M: np.ndarray) -> np.ndarray:
    """The rotation closest to M in Frobenius norm (SVD, det +1)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt
