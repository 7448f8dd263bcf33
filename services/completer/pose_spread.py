"""How far apart the poses are that explain a fruit's data about equally well.

Where little of a fruit is seen, fits from different rotations can end tens of degrees apart at
about the same cost: the data cannot tell them apart, and the kept fit's axis is then one guess
among several. A completion whose mesh the points cover below `spread_below_coverage` is
therefore fitted again from the restart rotations (pipeline._restart); of all its full fits,
those whose cost is within size_spread.COST_TOLERANCE of the kept fit's count as explaining the
data equally well, and the spread is the largest angle between their +z axes and the kept
fit's, with the largest distance between their centres. Unlike the diameter range, the
implausible fits count too: the pose bounds are the prior's, not the data's, and a fit outside
them at the same cost shows the views leave that freedom open (decision 027). A completion with
a single fit reports no spread (None): the LM covariance at one minimum was measured far
smaller than the actual axis errors, so it is not offered as one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.completer.size_spread import COST_TOLERANCE, RestartFits
from fruitmap.geometry import sim3


@dataclass(frozen=True)
class PoseSpread:
    """The spread of the fits that explain the data about equally well (the kept one included).

    `axis_determined` is False when their axes are more than the species' `max_axis_spread_deg`
    apart: the views do not fix the fruit's axis, whatever the status says of the fit."""

    axis_spread_deg: float
    centre_spread_m: float
    fits: int
    axis_determined: bool

    def to_json(self) -> dict:
        """The `pose_spread` object of result.json and fruits.json (docs/completer.md)."""
        return {
            "axis_spread_deg": self.axis_spread_deg,
            "centre_spread_m": self.centre_spread_m,
            "fits": self.fits,
            "axis_determined": self.axis_determined,
        }

    @classmethod
    def from_json(cls, document: dict) -> PoseSpread:
        return cls(
            axis_spread_deg=float(document["axis_spread_deg"]),
            centre_spread_m=float(document["centre_spread_m"]),
            fits=int(document["fits"]),
            axis_determined=bool(document["axis_determined"]),
        )


def pose_spread_json(spread: PoseSpread | None) -> dict | None:
    """`spread.to_json()`, or None for a completion with a single fit."""
    return None if spread is None else spread.to_json()


def equally_good_fits(fits: list, kept: int) -> list[int]:
    """Indices of the fits whose cost is at most (1 + COST_TOLERANCE) x the kept fit's,
    plausible or not; `kept` first."""
    limit = fits[kept].cost * (1.0 + COST_TOLERANCE)
    return [kept] + [i for i, fit in enumerate(fits) if i != kept and fit.cost <= limit]


def pose_spread(restarts: RestartFits | None, max_axis_spread_deg: float) -> PoseSpread | None:
    """The axis and centre spread of the restarts' equally good fits (None without restarts)."""
    if restarts is None or len(restarts.fits) < 2:
        return None
    chosen = equally_good_fits(restarts.fits, restarts.kept)
    poses = [restarts.fits[i].state.T_world_object for i in chosen]
    _, R_kept, centre_kept = sim3.split(poses[0])
    axis_deg, centre_m = 0.0, 0.0
    for T_world_object in poses[1:]:
        _, R, centre = sim3.split(T_world_object)
        cosine = float(np.clip(R[:, 2] @ R_kept[:, 2], -1.0, 1.0))
        axis_deg = max(axis_deg, float(np.degrees(np.arccos(cosine))))
        centre_m = max(centre_m, float(np.linalg.norm(centre - centre_kept)))
    return PoseSpread(axis_deg, centre_m, len(chosen), axis_deg <= max_axis_spread_deg)
