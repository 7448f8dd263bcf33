"""Procedural strawberries: conical to wedge / heart-shaped bodies, rounded shoulders at the calyx.

Shape model (unit shape first, then scaled to the sampled height; see `radial_mesh`):
a slightly blocky sphere, flattened into an elliptic cross-section (wedge-shaped fruit), tapered
from full width at the shoulders (+z, calyx end) to a blunt or sharp tip (-z), with a shallow
calyx dimple on the axis at the top, an optional groove down one side (two shoulders: the heart
shape), low-frequency irregularity and a slight bend. No calyx leaves are modelled: the top of the
bounding box is the shoulders.

The variety of real strawberries beyond that (the UPOV guideline's shapes: long conic and
wedged fruit, a neck below the calyx that moves the widest part down, as in biconic fruit, and
shoulders at different heights) is drawn from a second random stream per seed, so the first
stream's draws keep their values (the variety only lengthens or flattens some of them).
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
    # Narrower band just below the calyx (relative depth; 0 = none): the widest part moves down.
    neck_depth: float
    # One shoulder higher than the other (`radial_mesh.tilt_top`).
    shoulder_tilt: float
    shoulder_tilt_angle_rad: float


def strawberry_params(seed: int) -> StrawberryParams:
    """Draw the parameters of strawberry `seed` (deterministic)."""
    rng = np.random.default_rng([seed, 0x57A7])
    heart = rng.uniform() < 0.35
    height_m = rng.uniform(0.022, 0.048)
    aspect = rng.uniform(0.75, 1.2)
    flatness = rng.uniform(0.75, 1.0)
    variety = np.random.default_rng([seed, 0x57A7, 1])
    # Long conic fruit (a quarter) and strongly wedged ones (a fifth).
    if variety.uniform() < 0.25:
        aspect *= variety.uniform(1.1, 1.3)
    if variety.uniform() < 0.2:
        flatness *= variety.uniform(0.8, 0.92)
    neck = variety.uniform() < 0.4
    variety_fields = dict(
        neck_depth=float(variety.uniform(0.04, 0.12)) if neck else 0.0,
        shoulder_tilt=float(variety.uniform(0.0, 0.15)),
        shoulder_tilt_angle_rad=float(variety.uniform(0.0, 2.0 * np.pi)),
    )
    return StrawberryParams(
        height_m=float(height_m),
        aspect=float(aspect),
        flatness=float(flatness),
        flat_angle_rad=float(rng.uniform(0.0, np.pi)),
        tip_width=float(rng.uniform(0.05, 0.4)),
        taper_exponent=float(rng.uniform(0.35, 0.8)),
        blockiness=float(rng.uniform(1.9, 2.3)),
        calyx_depth=float(rng.uniform(0.06, 0.16)),
        heart_depth=float(rng.uniform(0.05, 0.12)) if heart else 0.0,
        heart_angle_rad=float(rng.uniform(0.0, 2.0 * np.pi)),
        **radial_mesh.draw_irregularity(rng, noise_range=(0.02, 0.045), bend_range=(0.0, 0.12)),
        **variety_fields,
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
    # Full width at the top, narrowing to the tip; an exponent < 1 keeps the sides convex. The
    # neck narrows a band just below the calyx (the unit shape's top is near z = 1).
    vertices = radial_mesh.taper_xy(
        vertices,
        lambda z: (
            (
                p.tip_width
                + (1.0 - p.tip_width) * np.clip((z + 1.0) / 2.0, 0.0, 1.0) ** p.taper_exponent
            )
            * (1.0 - p.neck_depth * np.exp(-0.5 * ((z - 0.8) / 0.15) ** 2))
        ),
    )
    vertices = radial_mesh.tilt_top(vertices, p.shoulder_tilt, p.shoulder_tilt_angle_rad)
    vertices = radial_mesh.bow(vertices, p.bend, p.bend_angle_rad)
    return radial_mesh.finish_mesh(vertices, p.height_m)
