"""Procedural strawberries: conical to wedge / heart-shaped bodies, rounded shoulders at the calyx.

Shape model (unit shape first, then scaled to the sampled height; see `radial_mesh`):
a slightly blocky sphere, flattened into an elliptic cross-section (wedge-shaped fruit), tapered
from full width at the shoulders (+z, calyx end) to a blunt or sharp tip (-z), with a shallow
calyx dimple on the axis at the top, an optional groove down one side (two shoulders: the heart
shape), low-frequency irregularity and a slight bend. No calyx leaves are modelled: the top of the
bounding box is the shoulders.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from fruitmap.shapes import radial_mesh


@dataclass(frozen=True)
class StrawberryParams(radial_mesh.Irregularity):
    """The random parameters of one strawberry; lengths relative to the unit shape unless `_m`."""

    height_m: float
    # Height / width at the shoulders.
    aspect: float
    # Width across / width along the wedge: 1 = round cross-section, smaller = flatter wedge.
    flatness: float
    flat_angle_rad: float
    # Width at the tip relative to the shoulders (0 = sharp point), and the taper curve exponent
    # (< 1 keeps the sides full, then narrows late: a blunt cone; > 1 a slender cone).
    tip_width: float
    taper_exponent: float
    blockiness: float
    calyx_depth: float
    # Heart shape: relative depth of a groove running down from the calyx on one side.
    heart_depth: float
    heart_angle_rad: float


def strawberry_params(seed: int) -> StrawberryParams:
    """Draw the parameters of strawberry `seed` (deterministic)."""
    rng = np.random.default_rng([seed, 0x57A7])
    heart = rng.uniform() < 0.35
    return StrawberryParams(
        height_m=float(rng.uniform(0.022, 0.048)),
        aspect=float(rng.uniform(0.75, 1.2)),
        flatness=float(rng.uniform(0.75, 1.0)),
        flat_angle_rad=float(rng.uniform(0.0, np.pi)),
        tip_width=float(rng.uniform(0.05, 0.4)),
        taper_exponent=float(rng.uniform(0.35, 0.8)),
        blockiness=float(rng.uniform(1.9, 2.3)),
        calyx_depth=float(rng.uniform(0.06, 0.16)),
        heart_depth=float(rng.uniform(0.05, 0.12)) if heart else 0.0,
        heart_angle_rad=float(rng.uniform(0.0, 2.0 * np.pi)),
        **radial_mesh.draw_irregularity(rng, noise_range=(0.02, 0.045), bend_range=(0.0, 0.12)),
    )


def _radius(directions: np.ndarray, p: StrawberryParams) -> np.ndarray:
    dz = np.clip(directions[:, 2], -1.0, 1.0)
    rho = np.hypot(directions[:, 0], directions[:, 1])
    theta = np.arccos(dz)
    phi = np.arctan2(directions[:, 1], directions[:, 0])
    radius = (rho**p.blockiness + np.abs(dz) ** p.blockiness) ** (-1.0 / p.blockiness)
    radius *= 1.0 - p.calyx_depth * np.exp(-0.5 * (theta / 0.3) ** 2)
    # The heart groove is deepest at the shoulders and fades towards the tip.
    groove = np.exp(12.0 * (np.cos(phi - p.heart_angle_rad) - 1.0))
    radius *= 1.0 - p.heart_depth * groove * rho * np.clip(0.5 + dz, 0.0, 1.0)
    return radial_mesh.irregular(
        radius, directions, seed=p.noise_seed, amplitude=p.noise_amplitude, max_frequency=3.0
    )


def generate_strawberry(seed: int) -> trimesh.Trimesh:
    """Watertight strawberry `seed` in the object frame (metres, bbox-centred, +z to calyx)."""
    return strawberry_from_params(strawberry_params(seed))


def strawberry_from_params(p: StrawberryParams) -> trimesh.Trimesh:
    """The mesh for explicit parameters."""
    vertices = radial_mesh.star_mesh(lambda d: _radius(d, p))
    c, s = np.cos(p.flat_angle_rad), np.sin(p.flat_angle_rad)
    # Flatten along one in-plane direction: rotate, scale, rotate back (a linear bijection).
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    scale = np.diag([1.0 / p.aspect, p.flatness / p.aspect, 1.0])
    vertices = vertices @ (R @ scale @ R.T).T
    # Full width at the top, narrowing to the tip; an exponent < 1 keeps the sides convex.
    vertices = radial_mesh.taper_xy(
        vertices,
        lambda z: (
            p.tip_width
            + (1.0 - p.tip_width) * np.clip((z + 1.0) / 2.0, 0.0, 1.0) ** p.taper_exponent
        ),
    )
    vertices = radial_mesh.bow(vertices, p.bend, p.bend_angle_rad)
    return radial_mesh.finish_mesh(vertices, p.height_m)
