"""Evenly spread points on a sphere (the Fibonacci lattice), for test scenes and studies."""

from __future__ import annotations

import numpy as np


def fibonacci_directions(count: int) -> np.ndarray:
    """`count` unit vectors spread evenly over the sphere, (count, 3)."""
    i = np.arange(count) + 0.5
    polar = np.arccos(1 - 2 * i / count)
    azimuth = np.pi * (1 + 5**0.5) * i
    return np.stack(
        [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)], axis=1
    )


def facing_hemisphere(
    centre: np.ndarray, radius: float, toward: np.ndarray, spacing: float
) -> np.ndarray:
    """Points of the sphere (`centre`, `radius`) on the half that faces the point `toward`,
    about `spacing` apart: what a camera at `toward` could see of it."""
    unit = fibonacci_directions(int(4 * np.pi * radius**2 / spacing**2))
    return centre + radius * unit[unit @ (np.asarray(toward) - centre) > 0]
