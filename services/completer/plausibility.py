"""Plausibility of a fitted pose: a result outside these bounds is reported, never hidden.

Bounds from the reference implementation's outlier rejection (design brief Sec. 3): the scale of
T_world_object (the prior's shapes are metric, so scale 1 means "as large as the prior's shape")
within [0.5, 1.25], and the fruit's +z (towards the peduncle) tilted at most 60 degrees from
world up; a larger tilt means a pitch or roll beyond 60 degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.geometry import sim3


@dataclass(frozen=True)
class PlausibilityBounds:
    scale_range: tuple[float, float] = (0.5, 1.25)
    max_tilt_deg: float = 60.0


def tilt_deg(T_world_object: np.ndarray) -> float:
    """Angle between the object's +z axis in the world and world +z (up), degrees."""
    _, R, _ = sim3.split(T_world_object)
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))


def check(T_world_object: np.ndarray, bounds: PlausibilityBounds) -> list[str]:
    """Human-readable reasons why the pose is implausible (empty when plausible)."""
    scale, _, _ = sim3.split(T_world_object)
    reasons = []
    low, high = bounds.scale_range
    if not low <= scale <= high:
        reasons.append(f"scale {scale:.3f} outside [{low}, {high}]")
    tilt = tilt_deg(T_world_object)
    if tilt > bounds.max_tilt_deg:
        reasons.append(f"tilt {tilt:.1f} deg from upright exceeds {bounds.max_tilt_deg:.0f} deg")
    return reasons
