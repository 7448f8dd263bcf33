"""What a residual block gives the solver: rows of residuals, their Jacobian and weights.

The parameters are x = [xi (7), z (C)]: a left sim(3) increment of T_object_world
(T <- exp(xi) T, see fruitmap.geometry.sim3) and the latent code. A block first names the
object-frame points where it needs the SDF (`query_points`), so that one decoder call serves
every block, then turns the decoded values into rows (`assemble`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fruitmap.completer.decoding import SdfSamples

POSE_DOF = 7


@dataclass
class FitState:
    """Current estimate: T_object_world (Sim(3), 4x4) and latent code (C,)."""

    T_object_world: np.ndarray
    latent: np.ndarray


@dataclass
class TermRows:
    """Rows of one loss term.

    The term's cost is sum(valid * weights * rho(residuals)) with rho the Huber function of
    threshold `huber` (np.inf: plain squares), so weights carry the paper's w / count.
    """

    name: str
    residuals: np.ndarray  # (m,)
    jacobian: np.ndarray  # (m, 7 + C)
    weights: np.ndarray  # (m,)
    huber: float
    valid: np.ndarray  # (m,) bool: rows this linearisation keeps (e.g. not occluded)


class ResidualBlock(Protocol):
    def query_points(self, state: FitState) -> np.ndarray:
        """Object-frame points (n, 3) where this block needs the SDF."""
        ...

    def assemble(self, state: FitState, samples: SdfSamples) -> list[TermRows]:
        """Rows of this block's terms from the SDF at the points of `query_points`."""
        ...


def sdf_parameter_rows(points_object: np.ndarray, samples: SdfSamples) -> np.ndarray:
    """dSDF/d[xi, z] per point (n, 7 + C): chain rule through x_o = exp(xi) T_ow p_w.

    dSDF/dxi = dSDF/dx_o [I | -[x_o]x | x_o]  (paper, Sec. III-C); dSDF/dz from the decoder.
    """
    g = samples.grad_point
    x = points_object
    rows = np.empty((len(x), POSE_DOF + samples.grad_latent.shape[1]))
    rows[:, :3] = g
    rows[:, 3:6] = np.cross(x, g)
    rows[:, 6] = np.sum(g * x, axis=1)
    rows[:, POSE_DOF:] = samples.grad_latent
    return rows
