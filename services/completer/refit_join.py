"""Refits that reach the first fit's minimum stop there (decision 036).

A completion covered below `spread_below_coverage` is fitted again from the restart rotations
to measure the pose spread, and keeps its first fit (pipeline._restart, decision 027). A refit
that has come within JOIN_AXIS_DEG, JOIN_CENTRE_M and JOIN_LOG_SCALE of the first fit's pose at
a cost within size_spread.COST_TOLERANCE of the first fit's is in the first fit's basin and
already explains the data about as well: its remaining steps would refine it inside that basin,
which tells the spread nothing new. So it stops after the accepted step that brought it there
(`lm.LmStatus.JOINED`), and the pose spread and the diameter range count it as it stands, one
of the fits that explain the data equally well. The restarts of a mostly unseen fruit, whose
lowest-cost fit becomes the answer, run every refit to its own stop.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fruitmap.completer.residual_block import FitState
from fruitmap.completer.size_spread import COST_TOLERANCE
from fruitmap.geometry import sim3

# False: every refit runs to its own stop (for A/B studies, as pipeline.LOCKSTEP_FITS).
JOIN_REFITS = True
# Within these of the first fit's pose a refit counts as having joined it: a third of the pose
# spread's threshold for an undetermined axis (30 deg), 3 mm and 3 % of scale.
JOIN_AXIS_DEG = 10.0
JOIN_CENTRE_M = 0.003
JOIN_LOG_SCALE = 0.03


def joins(first: FitState, first_cost: float) -> Callable[[FitState, float], bool]:
    """`stop_when` for lm.solve_steps: True once a state is within the join tolerances of
    `first` (axis angle, centre distance, log scale ratio) at a cost at most
    (1 + COST_TOLERANCE) x `first_cost`."""
    scale_0, R_0, centre_0 = sim3.split(first.T_world_object)
    axis_0 = R_0[:, 2]
    cos_limit = float(np.cos(np.radians(JOIN_AXIS_DEG)))
    cost_limit = (1.0 + COST_TOLERANCE) * first_cost

    def joined(state: FitState, cost: float) -> bool:
        if cost > cost_limit:
            return False
        scale, R, centre = sim3.split(state.T_world_object)
        return bool(
            float(R[:, 2] @ axis_0) >= cos_limit
            and float(np.linalg.norm(centre - centre_0)) <= JOIN_CENTRE_M
            and abs(float(np.log(scale / scale_0))) <= JOIN_LOG_SCALE
        )

    return joined
