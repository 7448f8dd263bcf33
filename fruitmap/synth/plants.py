"""Plant geometry: stems, petioles and leaf blades that occlude for real.

Leaves are thin curved blades (a grid over length x width): ovate outline, widest at about 40 %
of the length, folded along the midrib and drooping towards the tip, with a lighter midrib.
A callable `blocked(points) -> bool` from the scene keeps leaves out of the fruits: a leaf that
would cut a fruit is turned to another azimuth, or left out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fruitmap.synth.primitives import Part, concat, cross3, tube
from fruitmap.synth.profiles import RowProfile

Blocked = Callable[[np.ndarray], bool]
LEAF_SEGMENTS_U, LEAF_SEGMENTS_V = 8, 4


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def never_blocked(points: np.ndarray) -> bool:
    """For rows without fruits (the next row): nothing to keep clear of."""
    return False


def _probe_points(part: Part) -> np.ndarray:
    """Vertices and face centres: what must stay outside the fruits."""
    return np.concatenate([part.vertices, part.vertices[part.faces].mean(axis=1)])


def direction(azimuth_rad: float, elevation_rad: float) -> np.ndarray:
    """Unit vector at an azimuth (from +x towards +y) and an elevation above the horizon."""
    c = np.cos(elevation_rad)
    return np.array([c * np.cos(azimuth_rad), c * np.sin(azimuth_rad), np.sin(elevation_rad)])


def vary(colour: tuple[float, float, float], rng: np.random.Generator, amount: float) -> np.ndarray:
    """A colour with its brightness and hue jittered a little (no two leaves alike)."""
    brightness = 1.0 + rng.normal(0.0, amount)
    hue = 1.0 + rng.normal(0.0, amount * 0.6, size=3)
    return np.clip(np.asarray(colour) * brightness * hue, 0.0, 1.0)


def leaf_blade(
    base: np.ndarray,
    axis: np.ndarray,
    length_m: float,
    width_m: float,
    colour: np.ndarray,
    rng: np.random.Generator,
    droop: float = 0.3,
    fold: float = 0.25,
    roll_rad: float = 0.0,
) -> Part:
    """One leaf blade from `base` along `axis`; top side faces the face normals' direction."""
    u = np.linspace(0.0, 1.0, LEAF_SEGMENTS_U + 1)
    v = np.linspace(-1.0, 1.0, LEAF_SEGMENTS_V + 1)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    # Ovate outline: zero at both ends, widest near 40 % of the length.
    half_width = 0.5 * width_m * np.sin(np.pi * uu**0.75) ** 0.8
    along = length_m * uu
    across = half_width * vv
    lift = fold * np.abs(across) - droop * length_m * uu**2
    axis = _unit(axis)
    up = np.array([0.0, 0.0, 1.0]) - axis * axis[2]
    up = _unit(up) if np.linalg.norm(up) > 1e-6 else np.array([1.0, 0.0, 0.0])
    side = cross3(up, axis)
    # Roll the blade about its axis: leaves are not all held flat.
    side, up = (
        np.cos(roll_rad) * side + np.sin(roll_rad) * up,
        -np.sin(roll_rad) * side + np.cos(roll_rad) * up,
    )
    vertices = (
        base + along.reshape(-1, 1) * axis + across.reshape(-1, 1) * side + lift.reshape(-1, 1) * up
    )
    n_v = LEAF_SEGMENTS_V + 1
    i, j = np.meshgrid(np.arange(LEAF_SEGMENTS_U), np.arange(LEAF_SEGMENTS_V), indexing="ij")
    a = (i * n_v + j).reshape(-1)
    b, c, d = a + n_v, a + 1, a + n_v + 1
    # Winding so the normals point to `up` (the leaf's top side).
    faces = np.concatenate([np.stack([a, d, b], 1), np.stack([a, c, d], 1)]).astype(np.int64)
    colours = np.tile(colour, (len(faces), 1))
    colours *= rng.normal(1.0, 0.02, size=(len(faces), 1))
    midrib = np.concatenate([j.reshape(-1), j.reshape(-1)])
    on_midrib = (midrib == LEAF_SEGMENTS_V // 2 - 1) | (midrib == LEAF_SEGMENTS_V // 2)
    colours[on_midrib] = colours[on_midrib] * 1.12 + 0.01
    return Part(vertices, faces, np.clip(colours, 0, 1).astype(np.float32))


@dataclass
class Node:
    """A place on a stem where a leaf and maybe a fruit grow."""

    position: np.ndarray
    stem: int


def pepper_stems(x_m: float, profile: RowProfile, rng: np.random.Generator) -> list[np.ndarray]:
    """Polylines of the V-trained stems of one pepper plant rooted in the gutter at x."""
    stems = []
    bottom = profile.gutter_top_m
    heights = np.linspace(bottom, profile.stem_top_m, 24)
    for k in range(profile.stems_per_plant):
        sign = 1.0 if k % 2 == 0 else -1.0
        lean = np.radians(profile.stem_lean_deg * sign + rng.normal(0.0, 2.0))
        lean_y = np.radians(rng.normal(0.0, 3.0))
        rise = heights - bottom
        wiggle = 0.008 * np.sin(rise * rng.uniform(5, 9) + rng.uniform(0, 2 * np.pi))
        points = np.stack(
            [
                x_m + np.tan(lean) * rise + wiggle,
                rng.normal(0.0, 0.01) + np.tan(lean_y) * rise,
                heights,
            ],
            axis=1,
        )
        stems.append(points)
    return stems


def stem_nodes(
    stems: list[np.ndarray], profile: RowProfile, rng: np.random.Generator, top_m: float
) -> list[Node]:
    """Nodes up each stem at random spacing, from the bottom of the leafy band to `top_m`."""
    nodes = []
    lo, hi = profile.leaf_band_m[0], top_m
    for index, points in enumerate(stems):
        z = lo + rng.uniform(0.0, profile.node_spacing_m[1])
        while z < min(hi, points[-1, 2]):
            position = np.array(
                [
                    np.interp(z, points[:, 2], points[:, 0]),
                    np.interp(z, points[:, 2], points[:, 1]),
                    z,
                ]
            )
            nodes.append(Node(position, index))
            z += rng.uniform(*profile.node_spacing_m)
    return nodes


def pepper_leaf(
    node: Node,
    profile: RowProfile,
    rng: np.random.Generator,
    blocked: Blocked,
    azimuth_rad: float | None = None,
    size: float = 1.0,
    tries: int = 4,
) -> Part:
    """Petiole plus blade at a pepper node (random azimuth unless given), scaled by `size`;
    turned to another azimuth if it would cut a fruit, empty if nothing fits."""
    for attempt in range(tries):
        if azimuth_rad is None or attempt > 0:
            azimuth = rng.uniform(0.0, 2.0 * np.pi)
        else:
            azimuth = azimuth_rad + rng.normal(0.0, 0.3)
        petiole_dir = direction(azimuth, np.radians(rng.uniform(10.0, 45.0)))
        petiole_end = node.position + petiole_dir * rng.uniform(*profile.petiole_length_m) * size
        length = rng.uniform(*profile.leaf_length_m) * size
        width = length * rng.uniform(*profile.leaf_width_ratio)
        # Blades hang at all angles, so many show their face to the aisle, not just their edge.
        axis = direction(azimuth + rng.normal(0.0, 0.35), np.radians(rng.uniform(-60.0, 15.0)))
        colour = vary(profile.leaf_colour, rng, 0.12)
        blade = leaf_blade(
            petiole_end, axis, length, width, colour, rng,
            droop=rng.uniform(0.15, 0.5), fold=rng.uniform(0.05, 0.3),
            roll_rad=rng.normal(0.0, 0.6),
        )  # fmt: skip
        petiole = tube(
            np.stack([node.position, petiole_end]), 0.0018, vary(profile.stem_colour, rng, 0.08), 5
        )
        if not blocked(_probe_points(blade)) and not blocked(_probe_points(petiole)):
            return concat([petiole, blade])
    return Part.empty()


def strawberry_leaf(
    crown: np.ndarray,
    profile: RowProfile,
    rng: np.random.Generator,
    blocked: Blocked,
    tries: int = 4,
) -> Part:
    """A trifoliate strawberry leaf on a long petiole from the crown: up and out, or (towards
    the aisle) arching over the gutter edge and draping down among the hanging fruit."""
    edge_y, top = crown[1] - profile.gutter_half_width_m, profile.gutter_top_m
    for _ in range(tries):
        azimuth = rng.uniform(0.0, 2.0 * np.pi)
        length = rng.uniform(*profile.petiole_length_m)
        if -np.sin(azimuth) > 0.3 and rng.uniform() < 0.8:
            x = crown[0] + np.cos(azimuth) * 0.06
            rim = np.array([x, edge_y - 0.01, top + 0.03])
            tip = np.array(
                [x + rng.normal(0, 0.03), edge_y - rng.uniform(0.02, 0.08),
                 top - rng.uniform(0.04, 0.22)]
            )  # fmt: skip
            points = np.stack([crown, 0.5 * (crown + rim) + [0, 0, 0.03], rim, tip])
            leaflet_elevation = (-80.0, -35.0)
        else:
            elevation = np.radians(rng.uniform(35.0, 75.0))
            mid = crown + direction(azimuth, elevation) * length * 0.6
            bend = elevation - np.radians(rng.uniform(20.0, 50.0))
            points = np.stack([crown, mid, mid + direction(azimuth, bend) * length * 0.4])
            leaflet_elevation = (-35.0, 5.0)
        petiole = tube(points, 0.0015, vary(profile.stem_colour, rng, 0.08), 5)
        colour = vary(profile.leaf_colour, rng, 0.12)
        leaflets = []
        for k in range(profile.leaflets):
            spread = (k - (profile.leaflets - 1) / 2) * np.radians(rng.uniform(40.0, 60.0))
            leaflet_len = rng.uniform(*profile.leaf_length_m) * (1.0 if spread == 0 else 0.9)
            axis = direction(azimuth + spread, np.radians(rng.uniform(*leaflet_elevation)))
            leaflets.append(
                leaf_blade(
                    points[-1], axis, leaflet_len,
                    leaflet_len * rng.uniform(*profile.leaf_width_ratio),
                    colour, rng, droop=rng.uniform(0.05, 0.25), fold=rng.uniform(0.2, 0.45),
                    roll_rad=rng.normal(0.0, 0.4),
                )
            )  # fmt: skip
        leaf = concat([petiole, *leaflets])
        if not blocked(_probe_points(leaf)):
            return leaf
    return Part.empty()
