"""Surface consistency term L_s: the submap's points should lie on the SDF's zero level set."""

from __future__ import annotations

import numpy as np

from fruitmap.completer.decoding import SdfSamples
from fruitmap.completer.residual_block import (
    FitState,
    SdfRequests,
    TermRows,
    sdf_parameter_rows,
)
from fruitmap.geometry import sim3


class SurfaceBlock:
    """Residual D(T_ow p_w, z) per submap point, weight w_s / |P_S| (paper Eq. 1, Sec. III-C)."""

    def __init__(self, points_world: np.ndarray, *, weight: float, huber_m: float):
        self.points_world = np.asarray(points_world, dtype=np.float64)
        self.weight = float(weight)
        self.huber_m = float(huber_m)
        self._points_object = np.zeros((0, 3))

    def evaluate_steps(self, state: FitState) -> SdfRequests:
        self._points_object = sim3.act(state.T_object_world, self.points_world)
        n = len(self.points_world)
        residuals = yield self._points_object
        return [
            TermRows(
                name="surface",
                residuals=residuals,
                jacobian=None,
                weights=np.full(n, self.weight / max(n, 1)),
                huber=self.huber_m,
                valid=np.ones(n, dtype=bool),
            )
        ]

    def jacobian_points(self) -> np.ndarray:
        return self._points_object

    def jacobian(self, samples: SdfSamples) -> list[np.ndarray]:
        return [sdf_parameter_rows(self._points_object, samples)]
