"""Watertight fruit meshes from a star-shaped surface bent by injective maps.

Every procedural fruit is built the same way, which is why every one is watertight and outward
oriented by construction:

1. a star-shaped surface r(d) > 0 over the unit directions d of an icosphere (a positive radius
   per direction cannot self-intersect, and keeps the sphere's faces and their orientation);
2. smooth maps of R^3 that are injective with a positive Jacobian (anisotropic scale, a taper
   that scales x, y by a positive function of z, a bow that shifts x, y by a function of z, a
   tilt that shifts z monotonically on each vertical line): an embedded surface stays embedded
   and keeps its orientation;
3. a uniform scale to the target height and a shift that puts the bounding-box centre at the
   origin (the object frame of the design brief).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh

# 5120 faces: fine enough for a 3 mm stem cavity on a 120 mm pepper, cheap to render and sample.
ICOSPHERE_SUBDIVISIONS = 4


@lru_cache(maxsize=4)
def _unit_icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    directions = np.asarray(sphere.vertices, dtype=np.float64)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    directions.setflags(write=False)
    faces = np.asarray(sphere.faces, dtype=np.int64)
    faces.setflags(write=False)
    return directions, faces


def unit_directions(subdivisions: int = ICOSPHERE_SUBDIVISIONS) -> tuple[np.ndarray, np.ndarray]:
    """Unit vertex directions (V, 3) and outward faces (F, 3) of an icosphere (read-only)."""
    return _unit_icosphere(subdivisions)


def smooth_sphere_noise(
    directions: np.ndarray, rng: np.random.Generator, *, n_terms: int, max_frequency: float
) -> np.ndarray:
    """A random smooth function on the sphere with unit RMS-ish amplitude.

    A sum of plane waves cos(w·d + psi) with |w| <= max_frequency: low frequencies only, so it
    bends the surface like real fruit irregularity instead of roughening it.
    """
    axes = rng.normal(size=(n_terms, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    frequencies = rng.uniform(0.5, max_frequency, size=n_terms)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=n_terms)
    waves = np.cos(directions @ (axes * frequencies[:, None]).T + phases)
    return waves.sum(axis=1) * np.sqrt(2.0 / n_terms)


@dataclass(frozen=True)
class Irregularity:
    """What every species draws last for a fruit: how irregular it is and how it bends."""

    noise_amplitude: float  # relative amplitude of the smooth noise of `irregular`
    bend: float  # the bow of `bow`, and the direction it bends to
    bend_angle_rad: float
    noise_seed: int


def draw_irregularity(
    rng: np.random.Generator, noise_range: tuple[float, float], bend_range: tuple[float, float]
) -> dict:
    """The `Irregularity` fields of one fruit, drawn from `rng` in their order."""
    return {
        "noise_amplitude": float(rng.uniform(*noise_range)),
        "bend": float(rng.uniform(*bend_range)),
        "bend_angle_rad": float(rng.uniform(0.0, 2.0 * np.pi)),
        "noise_seed": int(rng.integers(0, 2**31)),
    }


def irregular(
    radius: np.ndarray,
    directions: np.ndarray,
    *,
    seed: int,
    amplitude: float,
    max_frequency: float,
    n_terms: int = 8,
) -> np.ndarray:
    """`radius` with the relative irregularity of real fruit: times 1 + `amplitude` x a smooth
    sphere noise (`smooth_sphere_noise`) drawn from `seed`."""
    noise = smooth_sphere_noise(
        directions, np.random.default_rng(seed), n_terms=n_terms, max_frequency=max_frequency
    )
    return radius * (1.0 + amplitude * noise)


def star_mesh(
    radius_fn: Callable[[np.ndarray], np.ndarray],
    subdivisions: int = ICOSPHERE_SUBDIVISIONS,
) -> np.ndarray:
    """Vertices r(d) d of a star-shaped surface; faces are those of `unit_directions`."""
    directions, _ = unit_directions(subdivisions)
    radii = radius_fn(directions)
    if np.any(radii <= 0.0) or not np.all(np.isfinite(radii)):
        raise ValueError("a star-shaped surface needs a finite positive radius everywhere")
    return directions * radii[:, None]


def taper_xy(vertices: np.ndarray, scale_of_z: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """(x, y, z) -> (s(z) x, s(z) y, z); injective and orientation preserving for s > 0."""
    scale = scale_of_z(vertices[:, 2])
    if np.any(scale <= 0.0):
        raise ValueError("taper scale must stay positive")
    out = vertices.copy()
    out[:, :2] *= scale[:, None]
    return out


def tilt_top(vertices: np.ndarray, amount: float, angle_rad: float) -> np.ndarray:
    """Shoulders at different heights: z += `amount` u w(z), u the distance along the in-plane
    direction `angle_rad`, w = clip(z, 0, 1)^2 (nothing below the middle of the unit shape).

    x and y are kept and z moves monotonically on every vertical line while 1 + amount u w'(z) > 0
    (|u| <= ~1 and w' <= 2 in the unit shape, so for amount < 0.5), hence a bijection with a
    positive Jacobian. Points on the axis (u = 0), the stem among them, do not move.
    """
    z = vertices[:, 2]
    u = vertices[:, 0] * np.cos(angle_rad) + vertices[:, 1] * np.sin(angle_rad)
    slope = 2.0 * np.clip(z, 0.0, 1.0) * amount * u
    if np.any(1.0 + slope <= 0.0):
        raise ValueError("shoulder tilt too large for this shape")
    out = vertices.copy()
    out[:, 2] += amount * u * np.clip(z, 0.0, 1.0) ** 2
    return out


def bow(vertices: np.ndarray, amount: float, angle_rad: float) -> np.ndarray:
    """Bow the centre line sideways (along the in-plane direction `angle_rad`) by up to `amount`
    at mid-height, parabolically, with zero offset at the lowest and highest z.

    Both ends stay on the z axis, so a bent fruit still points along +z: its tip-to-top axis is
    the frame's axis, the one rotation errors are measured on. (Shifting only the tip would lean
    that axis away from +z, and no fit could tell the lean from a tilt.) A shift of x, y by a
    function of z is a bijection with unit Jacobian determinant.
    """
    z = vertices[:, 2]
    z_low, z_high = float(z.min()), float(z.max())
    t = (2.0 * z - z_low - z_high) / (z_high - z_low)
    offset = amount * (1.0 - t**2)
    out = vertices.copy()
    out[:, 0] += offset * np.cos(angle_rad)
    out[:, 1] += offset * np.sin(angle_rad)
    return out


def finish_mesh(vertices: np.ndarray, height_m: float, subdivisions: int = ICOSPHERE_SUBDIVISIONS):
    """Scale uniformly to `height_m` along z, centre the bounding box at the origin, check it."""
    _, faces = unit_directions(subdivisions)
    z_extent = np.ptp(vertices[:, 2])
    vertices = vertices * (height_m / z_extent)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = vertices - 0.5 * (lo + hi)
    mesh = trimesh.Trimesh(vertices=vertices, faces=np.array(faces), process=False)
    # By construction these hold; checking is cheap and turns a parameter bug into a clear error.
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0):
        raise RuntimeError("procedural fruit mesh is not a closed outward surface")
    return mesh
