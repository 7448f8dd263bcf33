"""Everything behind and under the plants: floor foil, gutters and slabs, heating pipes, the
greenhouse wall far behind the next row. Textured with smooth noise so no surface is flat colour."""

from __future__ import annotations

import numpy as np

from fruitmap.synth.primitives import (
    Part,
    Texture,
    box,
    concat,
    textured_rectangle,
    tube,
    value_noise,
)
from fruitmap.synth.profiles import RowProfile

GROUND_CELL_M = 0.04
WALL_CELL_M = 0.05


def _noisy(base: tuple[float, float, float], amount: float, cell_m: float, seed: int, axes):
    """Colour function over two world axes: base colour with smooth blotches of +-amount."""
    base_array = np.asarray(base)

    def colour_of(centres: np.ndarray) -> np.ndarray:
        coarse = value_noise(centres[:, axes], cell_m * 8, seed)
        fine = value_noise(centres[:, axes], cell_m * 1.5, seed + 1)
        factor = 1.0 + amount * (0.7 * coarse + 0.3 * fine)
        return np.clip(base_array * factor[:, None], 0.0, 1.0)

    return colour_of


def ground(
    x_range: tuple[float, float], y_range: tuple[float, float], seed: int
) -> tuple[Part, Texture]:
    """White ground-cover foil with dirt blotches, z = 0."""
    (x0, x1), (y0, y1) = x_range, y_range
    return textured_rectangle(
        (x0, y0, 0.0), (x1 - x0, 0.0, 0.0), (0.0, y1 - y0, 0.0), GROUND_CELL_M / 2,
        _noisy((0.62, 0.62, 0.58), 0.25, GROUND_CELL_M, seed, [0, 1]),
    )  # fmt: skip


def back_wall(
    x_range: tuple[float, float], y_m: float, height_m: float, seed: int
) -> tuple[Part, Texture]:
    """The whitewashed greenhouse side far behind the next row."""
    x0, x1 = x_range
    return textured_rectangle(
        (x0, y_m, 0.0), (x1 - x0, 0.0, 0.0), (0.0, 0.0, height_m), WALL_CELL_M / 2,
        _noisy((0.68, 0.71, 0.69), 0.12, WALL_CELL_M, seed, [0, 2]),
    )  # fmt: skip


def gutter(x_range: tuple[float, float], y_m: float, profile: RowProfile) -> Part:
    """Steel gutter along the row with, for peppers, white slab bags on top of it."""
    x0, x1 = x_range
    hw, top = profile.gutter_half_width_m, profile.gutter_top_m
    parts = [box((x0, y_m - hw, top - profile.gutter_depth_m), (x1, y_m + hw, top - 0.02),
                 (0.40, 0.42, 0.45))]  # fmt: skip
    if profile.species == "strawberry":
        # Table-top trough: black substrate trough with a lighter rim.
        parts.append(box((x0, y_m - hw, top - 0.02), (x1, y_m + hw, top), (0.10, 0.10, 0.10)))
    else:
        slab = (0.86, 0.86, 0.82)
        parts.append(box((x0, y_m - hw * 0.8, top - 0.02), (x1, y_m + hw * 0.8, top), slab))
    return concat(parts)


def heating_pipes(x_range: tuple[float, float], y_m: float) -> Part:
    """The pair of pipe-rail heating pipes on the floor beside the row."""
    x0, x1 = x_range
    pipes = []
    for dy in (-0.3, 0.3):
        points = np.array([[x0, y_m + dy, 0.1], [x1, y_m + dy, 0.1]])
        pipes.append(tube(points, 0.026, (0.62, 0.63, 0.66), sides=12))
    return concat(pipes)
