"""What a residual block gives the solver: rows of residuals, their Jacobian and weights.

The parameters are x = [xi (7), z (C)]: a left sim(3) increment of T_object_world
(T <- exp(xi) T, see fruitmap.geometry.sim3) and the latent code. Evaluation has two phases so
that a trial step of the solver costs only SDF values, and so that one decoder call gives the
Jacobians of every block:

1. `evaluate_steps(state)`: residuals and weights (rows without a Jacobian), as a generator
   that yields the object-frame points it needs SDF values of (under the state's latent) and
   receives them (`SdfRequests`), so that a caller may decode the requests of several fits in
   one decoder call (fruitmap.completer.lockstep); `steps.run_steps` answers them one by one;
2. `jacobian_points()`: the object-frame points of the last evaluation whose SDF gradient the
   rows need (rows of negligible sensitivity are left out), then `jacobian(samples)` with the
   decoder's values and gradients at those points.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fruitmap.completer.decoding import SdfSamples
from fruitmap.geometry import sim3

POSE_DOF = 7

SdfValues = Callable[[np.ndarray], np.ndarray]
# Yields (n, 3) object-frame points, receives their (n,) SDF values, returns the term rows.
SdfRequests = Generator[np.ndarray, np.ndarray, list["TermRows"]]


@dataclass
class FitState:
    """Current estimate: T_object_world (Sim(3), 4x4) and latent code (C,).

    The solver moves T_object_world (the points' map into the object frame); a caller reads the
    object's pose in the world, `T_world_object`.
    """

    T_object_world: np.ndarray
    latent: np.ndarray

    @classmethod
    def at(cls, T_world_object: np.ndarray, latent: np.ndarray) -> FitState:
        """The state of an object at pose `T_world_object` with shape code `latent`."""
        return cls(sim3.inverse(np.asarray(T_world_object, dtype=np.float64)), latent)

    @property
    def T_world_object(self) -> np.ndarray:
        """The object's pose in the world (Sim(3), rotation block = scale x R)."""
        return sim3.inverse(self.T_object_world)


@dataclass
class TermRows:
    """Rows of one loss term.

    The term's cost is sum(valid * weights * rho(residuals)) with rho the Huber function of
    threshold `huber` (np.inf: plain squares), so weights carry the paper's w / count.
    `jacobian` is None until the rows are linearised.
    """

    name: str
    residuals: np.ndarray  # (m,)
    jacobian: np.ndarray | None  # (m, 7 + C)
    weights: np.ndarray  # (m,)
    huber: float
    valid: np.ndarray  # (m,) bool: rows this evaluation keeps (e.g. not occluded)


class ResidualBlock(Protocol):
    def evaluate_steps(self, state: FitState) -> SdfRequests: ...

    def jacobian_points(self) -> np.ndarray: ...

    def jacobian(self, samples: SdfSamples) -> list[np.ndarray]:
        """One Jacobian per term returned by the last `evaluate_steps`, same order."""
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
