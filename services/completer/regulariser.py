"""Latent regulariser L_r = ||z||^2 (paper, Sec. III-C): keeps the shape near the prior's codes."""

from __future__ import annotations

import numpy as np

from fruitmap.completer.decoding import SdfSamples
from fruitmap.completer.residual_block import POSE_DOF, FitState, SdfRequests, TermRows


class LatentBlock:
    """Residuals z (C rows), Jacobian [0 | I], weight w_r (not divided by a count)."""

    def __init__(self, latent_size: int, *, weight: float):
        self.latent_size = int(latent_size)
        self.weight = float(weight)

    def evaluate_steps(self, state: FitState) -> SdfRequests:
        yield from ()  # no decoder work
        c = self.latent_size
        return [
            TermRows(
                name="latent",
                residuals=np.asarray(state.latent, dtype=np.float64).copy(),
                jacobian=None,
                weights=np.full(c, self.weight),
                huber=np.inf,
                valid=np.ones(c, dtype=bool),
            )
        ]

    def jacobian_points(self) -> np.ndarray:
        return np.zeros((0, 3))

    def jacobian(self, samples: SdfSamples) -> list[np.ndarray]:
        c = self.latent_size
        jacobian = np.zeros((c, POSE_DOF + c))
        jacobian[:, POSE_DOF:] = np.eye(c)
        return [jacobian]
