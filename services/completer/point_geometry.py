"""Points that cannot be a fruit's submap: a line, or nowhere near the views sent with them.

Both passed the codec's per-field checks and came back CONVERGED (100 collinear points; a
sphere's points moved 0.5 m and 50 m away from their views): the prior fits a plausible fruit
to almost anything. The request codec refuses them with INVALID_ARGUMENT:

- DEGENERATE_POINTS: the points' spread across their main direction is below that of a strip
  one submap voxel wide (FRUIT_VOXEL_M / sqrt(12), 0.87 mm): at the submap's resolution they
  are a line and say nothing of the surface across it. A fruit seen from one side only is a
  curved patch, spread in two directions: 50 points (MIN_POINTS) 3 mm apart within the largest
  fruit's 12 cm fill a strip two voxels wide at least (1.7 mm). Flat sets are not refused: a
  small patch of a large fruit is flat within the sensor's noise.
- POINTS_NOT_IN_VIEWS: a view in which no point projects into the crop, in front of the
  camera, within the species' diameter (2 x radius_bound_m) of the depth the view measured on
  the fruit's mask. Every point of a fruit lies within its diameter of any surface point of it,
  and projects into a crop of the fruit, whichever side the view sees; a view that sees none of
  the points shows another place (a wrong pose, or points in another frame).
"""

from __future__ import annotations

import math

import numpy as np

from fruitmap.completer.types import ViewObservation
from fruitmap.errors import InvalidArgumentError
from fruitmap.geometry import sim3
from fruitmap.geometry.camera import project
from fruitmap.map_resolution import FRUIT_VOXEL_M

# The RMS spread of points uniform across a strip one submap voxel wide.
MIN_CROSS_SPREAD_M = FRUIT_VOXEL_M / math.sqrt(12.0)
# Points tested against each view first (evenly strided): a subset of a real fruit's points
# answers as all of them do, at a fixed cost for a 5M-point request; only a view the subset
# misses is tested with every point before it is refused.
MAX_VIEW_TEST_POINTS = 4096


def cross_spread_m(points: np.ndarray) -> float:
    """RMS spread of `points` (N, 3) along their second principal direction (0 on a line)."""
    centred = points - points.mean(axis=0)
    # The covariance's eigenvalues (largest first) are the variances along the principal
    # directions; a 3 x 3 product keeps the cost linear in N.
    variances = np.linalg.svd(centred.T @ centred / len(points), compute_uv=False)
    return float(math.sqrt(max(variances[1], 0.0)))


def check_not_a_line(points: np.ndarray, field: str = "points") -> None:
    """Raises DEGENERATE_POINTS when `points` lie within one submap voxel of a line."""
    spread = cross_spread_m(points)
    if spread < MIN_CROSS_SPREAD_M:
        raise InvalidArgumentError(
            f"{field}: the {len(points)} points lie on a line (RMS spread across it "
            f"{spread * 1000:.2f} mm, at least {MIN_CROSS_SPREAD_M * 1000:.2f} mm = one "
            f"{FRUIT_VOXEL_M * 1000:g} mm voxel is needed): a fruit's surface spans two "
            "directions",
            reason="DEGENERATE_POINTS",
            metadata={"field": field},
        )


def points_in_view(points: np.ndarray, view: ViewObservation, reach_m: float) -> int:
    """How many of `points` project into the view's crop, in front of the camera, at most
    `reach_m` nearer or farther than the depth measured on the view's mask."""
    height, width = view.depth_m.shape
    T_camera_world = sim3.inverse(np.asarray(view.T_world_camera, dtype=np.float64))
    uv, z = project(np.asarray(view.K, dtype=np.float64), T_camera_world, points)
    measured = view.depth_m[view.mask & (view.depth_m > 0)]
    near, far = (measured.min(), measured.max()) if measured.size else (0.0, np.inf)
    with np.errstate(invalid="ignore"):
        inside = (
            (z > 0)
            & (uv[:, 0] >= 0)
            & (uv[:, 0] < width)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] < height)
            & (z >= near - reach_m)
            & (z <= far + reach_m)
        )
    return int(np.count_nonzero(inside))


def check_views_see_points(
    points: np.ndarray, views: list[ViewObservation], radius_bound_m: float
) -> None:
    """Raises POINTS_NOT_IN_VIEWS naming the first view that sees none of `points`."""
    subset = points[:: max(1, math.ceil(len(points) / MAX_VIEW_TEST_POINTS))]
    reach_m = 2.0 * radius_bound_m
    for i, view in enumerate(views):
        # The subset answers for a real fruit's points; all of them decide a refusal.
        if points_in_view(subset, view, reach_m) == 0 and (
            len(subset) == len(points) or points_in_view(points, view, reach_m) == 0
        ):
            raise InvalidArgumentError(
                f"views[{i}]: none of the points projects into this view within "
                f"{reach_m * 100:g} cm (the species' diameter) of the depth it measured on the "
                "fruit; the view and the points show different places (check t_world_camera "
                "and that points and poses share a world frame)",
                reason="POINTS_NOT_IN_VIEWS",
                metadata={"field": f"views[{i}]"},
            )
