"""Procedural sweet peppers: 3 or 4 lobes, shoulders around a stem cavity, tapered blossom end.

Shape model (unit shape first, then scaled to the sampled height; see `radial_mesh`):
a superquadric of revolution (blocky for exponent > 2) whose radius is modulated around the axis
by one bump per lobe (each lobe with its own size and angle jitter), pulled in on the axis at the
top (stem cavity, the peduncle end, +z) and a little at the bottom (blossom end), roughened by
low-frequency noise, then squeezed to the sampled width/height ratio, tapered towards the bottom
and bent slightly sideways. No peduncle stub: the top of the bounding box is the lobe shoulders.

The variety of real peppers beyond that (one lobe often smaller, shoulders at different heights,
the stem set off the axis, pointed blossom ends of triangular and Romano types; the UPOV
guideline's shapes in longitudinal section) is drawn from a second random stream per seed, so the
first stream's draws keep their values (the variety only adjusts a smaller lobe's angles and
size, and caps a pointed pepper's aspect to keep its width).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from fruitmap.shapes import radial_mesh

MIN_WIDTH_M = 0.05


@dataclass(frozen=True)
class SweetPepperParams(radial_mesh.Irregularity):
    """The random parameters of one pepper; lengths relative to the unit shape unless `_m`."""

    height_m: float
    n_lobes: int
    # Height / width of the body: ~1 for blocky bell peppers, up to ~1.8 for elongated ones.
    aspect: float
    # Superquadric exponent of the side profile: 2 = round, larger = blockier.
    blockiness: float
    # Lobe centres and relative sizes; grooves (creases) between neighbouring lobes, with their
    # relative radial depth and sharpness (von Mises concentration: larger = narrower crease).
    lobe_angles_rad: tuple[float, ...]
    lobe_sizes: tuple[float, ...]
    groove_depth: float
    groove_sharpness: float
    # Stem cavity at +z: relative depth and angular half-width.
    cavity_depth: float
    cavity_width_rad: float
    blossom_dimple_depth: float
    # Bottom width / top width (taper towards the blossom end).
    taper: float
    # Cross-section ellipticity (x / y).
    ellipticity: float
    # Which lobe was drawn smaller (already in `lobe_angles_rad` and `lobe_sizes`), -1 if none.
    small_lobe: int
    # One shoulder higher than the other (`radial_mesh.tilt_top`).
    shoulder_tilt: float
    shoulder_tilt_angle_rad: float
    # The stem cavity's centre, tilted from +z by `cavity_offset_rad` towards an azimuth.
    cavity_offset_rad: float
    cavity_offset_angle_rad: float
    # A rounded point at the blossom end (0 = none; triangular and Romano types).
    blossom_point: float


def sweet_pepper_params(seed: int) -> SweetPepperParams:
    """Draw the parameters of pepper `seed` (deterministic)."""
    rng = np.random.default_rng([seed, 0x5EE7])
    n_lobes = int(rng.choice([3, 4], p=[0.45, 0.55]))
    # Most peppers are bell-like; a minority is elongated (Lamuyo / Romano types).
    elongation = rng.uniform() ** 2
    aspect = 0.95 + 0.9 * elongation
    start = rng.uniform(0.0, 2.0 * np.pi)
    spacing = 2.0 * np.pi / n_lobes
    angles = start + spacing * np.arange(n_lobes) + rng.uniform(-0.18, 0.18, n_lobes)
    height_m = rng.uniform(0.062, 0.118)
    # Keep the body at least MIN_WIDTH_M wide: narrower would be a chilli, not a sweet pepper.
    aspect = min(aspect, height_m / MIN_WIDTH_M)
    # The first stream's draws, in the order they always had.
    blockiness = rng.uniform(2.3, 3.6) - 0.6 * elongation
    lobe_sizes = rng.uniform(0.88, 1.12, n_lobes)
    first = dict(
        height_m=float(height_m),
        n_lobes=n_lobes,
        aspect=float(aspect),
        blockiness=float(blockiness),
        groove_depth=float(rng.uniform(0.08, 0.16)),
        groove_sharpness=float(rng.uniform(8.0, 20.0)),
        cavity_depth=float(rng.uniform(0.25, 0.4)),
        cavity_width_rad=float(rng.uniform(0.2, 0.3)),
        blossom_dimple_depth=float(rng.uniform(0.03, 0.1)),
        taper=float(rng.uniform(0.7, 0.95) - 0.35 * elongation),
        ellipticity=float(rng.uniform(0.9, 1.1)),
        **radial_mesh.draw_irregularity(
            rng, noise_range=(0.012, 0.03), bend_range=(0.0, 0.05 + 0.12 * elongation)
        ),
    )
    variety = np.random.default_rng([seed, 0x5EE7, 1])
    small_lobe = int(variety.integers(n_lobes)) if variety.uniform() < 0.5 else -1
    if small_lobe >= 0:
        # A smaller lobe is narrower (its neighbours turn towards it, so the creases either side
        # close in) and a little less full.
        shift = variety.uniform(0.1, 0.2) * spacing
        angles[(small_lobe - 1) % n_lobes] += shift
        angles[(small_lobe + 1) % n_lobes] -= shift
        lobe_sizes[small_lobe] *= variety.uniform(0.92, 0.97)
    # Pointed blossom ends belong mostly to the longer types.
    pointed = variety.uniform() < 0.15 + 0.5 * elongation
    blossom_point = variety.uniform(0.1, 0.3) if pointed else 0.0
    # The point lengthens the unit shape's lower half by about its size: keep the width.
    first["aspect"] = float(min(aspect, height_m / (MIN_WIDTH_M * (1.0 + 0.5 * blossom_point))))
    return SweetPepperParams(
        **first,
        lobe_angles_rad=tuple(float(a) for a in angles),
        lobe_sizes=tuple(float(s) for s in lobe_sizes),
        small_lobe=small_lobe,
        shoulder_tilt=float(variety.uniform(0.0, 0.2)),
        shoulder_tilt_angle_rad=float(variety.uniform(0.0, 2.0 * np.pi)),
        cavity_offset_rad=float(variety.uniform(0.0, 0.12)),
        cavity_offset_angle_rad=float(variety.uniform(0.0, 2.0 * np.pi)),
        blossom_point=float(blossom_point),
    )


def _groove_field(phi: np.ndarray, p: SweetPepperParams) -> np.ndarray:
    """About 1 on the crease half-way between neighbouring lobes, 0 on the lobes."""
    angles = np.asarray(p.lobe_angles_rad)
    following = np.roll(angles, -1) + np.where(
        np.arange(len(angles)) == len(angles) - 1, 2 * np.pi, 0
    )
    grooves = 0.5 * (angles + following)
    return sum(np.exp(p.groove_sharpness * (np.cos(phi - g) - 1.0)) for g in grooves)


def _lobe_size_field(phi: np.ndarray, p: SweetPepperParams) -> np.ndarray:
    """Relative radius change of each lobe around its centre (unequal lobes)."""
    return sum(
        (size - 1.0) * np.exp(3.0 * (np.cos(phi - angle) - 1.0))
        for angle, size in zip(p.lobe_angles_rad, p.lobe_sizes, strict=True)
    )


def _radius(directions: np.ndarray, p: SweetPepperParams) -> np.ndarray:
    dz = np.clip(directions[:, 2], -1.0, 1.0)
    rho = np.hypot(directions[:, 0], directions[:, 1])
    theta = np.arccos(dz)
    phi = np.arctan2(directions[:, 1], directions[:, 0])
    # Superquadric of revolution: flat top and bottom, straight sides for blockiness > 2.
    radius = (rho**p.blockiness + np.abs(dz) ** p.blockiness) ** (-1.0 / p.blockiness)
    # Lobes fade out at the poles (rho -> 0) and are strongest at the blossom end, where real
    # peppers stand on their lobes.
    lobe_weight = rho * (1.0 + 0.4 * np.clip(-dz, 0.0, 1.0))
    radius *= 1.0 - p.groove_depth * _groove_field(phi, p) * lobe_weight
    radius *= 1.0 + _lobe_size_field(phi, p) * lobe_weight
    sin_offset = np.sin(p.cavity_offset_rad)
    cavity_axis = np.array(
        [
            sin_offset * np.cos(p.cavity_offset_angle_rad),
            sin_offset * np.sin(p.cavity_offset_angle_rad),
            np.cos(p.cavity_offset_rad),
        ]
    )
    from_cavity = np.arccos(np.clip(directions @ cavity_axis, -1.0, 1.0))
    radius *= 1.0 - p.cavity_depth * np.exp(-0.5 * (from_cavity / p.cavity_width_rad) ** 2)
    from_blossom = np.pi - theta
    # A pointed end keeps only a trace of the dimple at its tip.
    dimple = p.blossom_dimple_depth * (1.0 - 0.7 * (p.blossom_point > 0.0))
    radius *= 1.0 - dimple * np.exp(-0.5 * (from_blossom / 0.35) ** 2)
    radius *= 1.0 + p.blossom_point * np.exp(-0.5 * (from_blossom / 0.6) ** 2)
    return radial_mesh.irregular(
        radius, directions, seed=p.noise_seed, amplitude=p.noise_amplitude, max_frequency=2.5
    )


def sweet_pepper_from_params(p: SweetPepperParams) -> trimesh.Trimesh:
    """The mesh for explicit parameters (lets tests and tools vary one parameter at a time)."""
    vertices = radial_mesh.star_mesh(lambda d: _radius(d, p))
    vertices[:, 0] *= p.ellipticity / p.aspect
    vertices[:, 1] /= p.aspect
    # The unit shape spans z in about [-1, 1]: scale 1 at the shoulders, `taper` at the bottom.
    vertices = radial_mesh.taper_xy(
        vertices, lambda z: p.taper + (1.0 - p.taper) * np.clip(0.5 * (z + 1.0), 0.0, 1.0) ** 0.8
    )
    vertices = radial_mesh.tilt_top(vertices, p.shoulder_tilt, p.shoulder_tilt_angle_rad)
    vertices = radial_mesh.bow(vertices, p.bend, p.bend_angle_rad)
    return radial_mesh.finish_mesh(vertices, p.height_m)


def generate_sweet_pepper(seed: int) -> trimesh.Trimesh:
    """Watertight sweet pepper `seed` in the object frame (metres, bbox-centred, +z to peduncle)."""
    return sweet_pepper_from_params(sweet_pepper_params(seed))
