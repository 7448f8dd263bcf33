"""Plausibility of a fitted pose: a result outside these bounds is reported, never hidden.

The reference implementation rejects a scale outside [0.5, 1.25] and a pitch or roll beyond 60
degrees (design brief Sec. 3). Our priors are metric and their latent codes carry size too, so
the Sim(3) scale is "size relative to the prior's mean shape", and the fitted regulariser pushes
the size into it: the plausible range is the species' height range (fruitmap.species) divided by
the mean shape's height, widened by 15 % on each side (sweet pepper: about 0.57-1.53;
strawberry about 0.51-1.73). Tilt: the fruit's +z (towards the peduncle) at most 60 degrees
from world up (decision 017).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.geometry import sim3


@dataclass(frozen=True)
class PlausibilityBounds:
    scale_range: tuple[float, float] = (0.5, 1.25)
    max_tilt_deg: float = 60.0
    # The solver may go this much beyond scale_range (its admissible region, decision 017).
    admissible_scale_factors: tuple[float, float] = (0.75, 1.25)


def bounds_for(
    height_range_m: tuple[float, float],
    mean_height_m: float,
    *,
    scale_factors: tuple[float, float] = (0.85, 1.15),
    admissible_scale_factors: tuple[float, float] = (0.75, 1.25),
    max_tilt_deg: float = 60.0,
) -> PlausibilityBounds:
    """Scale bounds from the species' height range (widened by `scale_factors`) against the
    prior's mean shape height; the other values are the species' (fruitmap.species_definition)."""
    low, high = height_range_m
    widen_low, widen_high = scale_factors
    return PlausibilityBounds(
        scale_range=(widen_low * low / mean_height_m, widen_high * high / mean_height_m),
        max_tilt_deg=max_tilt_deg,
        admissible_scale_factors=admissible_scale_factors,
    )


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
