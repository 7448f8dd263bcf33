"""Drop submap points that the views contradict: seen through, or seen but not as fruit.

A segmenter's masks are a pixel or two off at the fruit's outline, so a mapper's submap holds
some leaf and background points next to the fruit; when they touch it they survive the DBSCAN
clean-up (measured on the benchmark strawberries: up to 13 % of the cleaned points, 5-35 mm off
the surface). Another view usually contradicts them, in one of two ways (a form of space
carving):
- free space: the view measured depth more than `tolerance_m` BEHIND the point at every
  measured pixel of a small window around its projection, so its rays passed through where the
  point is;
- not fruit: the view sees the point (measured depth within `tolerance_m`) at every measured
  pixel of the window, and none of the window's pixels is in the fruit's mask.
The window (± `window_px`) keeps the points at the outline, where 1-px mask and depth edges
disagree. Points outside a view's crop, or behind a closer surface, get no vote from it. A point
is dropped when at least `min_votes` views contradict it.
"""

from __future__ import annotations

import cv2
import numpy as np

from fruitmap.completer.types import ViewObservation
from fruitmap.geometry import sim3
from fruitmap.geometry.camera import project


def contradicted_points(
    points_world: np.ndarray,
    views: list[ViewObservation],
    *,
    tolerance_m: float = 0.01,
    window_px: int = 2,
    min_votes: int = 1,
) -> np.ndarray:
    """Bool (N,): True where at least `min_votes` views contradict the point."""
    votes = np.zeros(len(points_world), dtype=np.int64)
    window = np.ones((2 * window_px + 1, 2 * window_px + 1), np.uint8)

    def window_min(image):
        # Square-window minimum (erosion); replicated borders, as scipy's mode="nearest", which
        # it equals bit for bit at about 7x the speed.
        return cv2.erode(image, window, borderType=cv2.BORDER_REPLICATE)

    def window_max(image):
        return cv2.dilate(image, window, borderType=cv2.BORDER_REPLICATE)

    for view in views:
        # float32, the depth's own type: the window extremes are the same values, compared
        # with float64 depths alike, at half the memory (a 4096 x 4096 crop: 64 MB a filter).
        depth = np.asarray(view.depth_m, dtype=np.float32)
        if depth.size == 0:
            continue  # an empty crop sees nothing (and OpenCV's filters refuse it)
        measured = depth > 0.0
        # Window extremes of the measured depth (no measurement: neutral for each test).
        nearest = window_min(np.where(measured, depth, np.inf))
        farthest = window_max(np.where(measured, depth, -np.inf))
        any_measured = window_max(measured.astype(np.uint8)) > 0
        fruit_near = window_max(np.asarray(view.mask, dtype=np.uint8)) > 0
        T_camera_world = sim3.inverse(np.asarray(view.T_world_camera, dtype=np.float64))
        uv, z = project(np.asarray(view.K, dtype=np.float64), T_camera_world, points_world)
        height, width = depth.shape
        with np.errstate(invalid="ignore"):
            col, row = np.rint(uv[:, 0]), np.rint(uv[:, 1])
            inside = (z > 0) & (col >= 0) & (col < width) & (row >= 0) & (row < height)
        index = np.nonzero(inside)[0]
        r, c = row[index].astype(int), col[index].astype(int)
        seen_through = nearest[r, c] > z[index] + tolerance_m
        seen_not_fruit = (
            (nearest[r, c] >= z[index] - tolerance_m)
            & (farthest[r, c] <= z[index] + tolerance_m)
            & ~fruit_near[r, c]
        )
        votes[index] += any_measured[r, c] & (seen_through | seen_not_fruit)
    return votes >= min_votes
