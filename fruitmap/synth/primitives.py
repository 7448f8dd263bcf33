"""Coloured triangle meshes the synthetic scene is built from: tubes, boxes, subdivided planes.

A `Part` is vertices, faces and one albedo per face (linear RGB in [0, 1]); many parts of one kind
are concatenated into one ray-casting geometry, so the colour lookup is a single index.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass
class Part:
    vertices: np.ndarray  # (V,3) float64, world frame
    faces: np.ndarray  # (F,3) int64
    colours: np.ndarray  # (F,3) float32 albedo

    @staticmethod
    def empty() -> Part:
        return Part(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3), np.float32))


def concat(parts: Sequence[Part]) -> Part:
    """One part holding all `parts` (faces re-indexed)."""
    parts = [p for p in parts if len(p.faces)]
    if not parts:
        return Part.empty()
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    return Part(
        np.concatenate([p.vertices for p in parts]),
        np.concatenate([p.faces + o for p, o in zip(parts, offsets, strict=True)]),
        np.concatenate([p.colours for p in parts]).astype(np.float32),
    )


def _uniform_colours(n_faces: int, colour: Sequence[float]) -> np.ndarray:
    return np.tile(np.asarray(colour, dtype=np.float32), (n_faces, 1))


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of (..., 3) arrays; np.cross costs more than the arithmetic on tiny inputs."""
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def tube(
    points: np.ndarray, radius: float | np.ndarray, colour: Sequence[float], sides: int = 8
) -> Part:
    """A closed tube along a polyline (stems, petioles, pedicels, pipes).

    Ring frames come from one fixed reference axis, the world axis least aligned with the
    polyline's overall direction: no twist for the gently curving tubes of a plant, and no
    per-ring loop.
    """
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    radii = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    tangents = np.gradient(points, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    reference = np.eye(3)[np.argmin(np.abs(tangents.sum(axis=0)))]
    side = cross3(tangents, reference)
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    other = cross3(tangents, side)
    angles = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    offsets = (
        np.cos(angles)[None, :, None] * side[:, None, :]
        + np.sin(angles)[None, :, None] * other[:, None, :]
    )
    rings = points[:, None, :] + radii[:, None, None] * offsets
    vertices = np.concatenate([rings.reshape(-1, 3), points[[0, -1]]])
    j = np.arange(sides)
    i = np.arange(n - 1)[:, None]
    a, b = i * sides + j, i * sides + (j + 1) % sides
    c, d = a + sides, b + sides
    start, end = n * sides, n * sides + 1
    last = (n - 1) * sides
    faces = np.concatenate(
        [
            np.stack([a, b, d], -1).reshape(-1, 3),
            np.stack([a, d, c], -1).reshape(-1, 3),
            np.stack([np.full(sides, start), (j + 1) % sides, j], 1),
            np.stack([np.full(sides, end), last + j, last + (j + 1) % sides], 1),
        ]
    ).astype(np.int64)
    return Part(vertices, faces, _uniform_colours(len(faces), colour))


def box(lo: Sequence[float], hi: Sequence[float], colour: Sequence[float]) -> Part:
    """An axis-aligned box with outward faces."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    vertices = lo + corners * (hi - lo)
    faces = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
        dtype=np.int64,
    )  # fmt: skip
    return Part(vertices, faces, _uniform_colours(len(faces), colour))


@dataclass
class Texture:
    """An image spread over the rectangle origin + s axis_u + t axis_v, s and t in [0, 1)."""

    origin: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    image: np.ndarray  # (N_u, N_v, 3) float32 albedo

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """Albedo at world points on the rectangle (nearest texel)."""
        offset = points - self.origin.astype(points.dtype)
        n_u, n_v = self.image.shape[:2]
        to_s = (self.axis_u / np.dot(self.axis_u, self.axis_u)).astype(points.dtype)
        to_t = (self.axis_v / np.dot(self.axis_v, self.axis_v)).astype(points.dtype)
        s = np.einsum("ij,j->i", offset, to_s)
        t = np.einsum("ij,j->i", offset, to_t)
        i = np.clip((s * n_u).astype(np.int64), 0, n_u - 1)
        j = np.clip((t * n_v).astype(np.int64), 0, n_v - 1)
        return self.image[i, j]


def textured_rectangle(
    origin: np.ndarray,
    axis_u: np.ndarray,
    axis_v: np.ndarray,
    texel_m: float,
    colour_of: Callable[[np.ndarray], np.ndarray],
) -> tuple[Part, Texture]:
    """A rectangle of two triangles and its texture, `colour_of(points (N,3)) -> (N,3)` sampled
    every `texel_m`. Two big triangles instead of a fine grid keep the ray caster fast."""
    origin, axis_u, axis_v = (np.asarray(a, dtype=np.float64) for a in (origin, axis_u, axis_v))
    n_u = max(1, int(np.linalg.norm(axis_u) / texel_m))
    n_v = max(1, int(np.linalg.norm(axis_v) / texel_m))
    s, t = np.meshgrid((np.arange(n_u) + 0.5) / n_u, (np.arange(n_v) + 0.5) / n_v, indexing="ij")
    centres = origin + s.reshape(-1, 1) * axis_u + t.reshape(-1, 1) * axis_v
    image = np.asarray(colour_of(centres), dtype=np.float32).reshape(n_u, n_v, 3)
    vertices = np.stack([origin, origin + axis_u, origin + axis_u + axis_v, origin + axis_v])
    faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    mean = image.reshape(-1, 3).mean(axis=0)
    return Part(vertices, faces, np.tile(mean, (2, 1)).astype(np.float32)), Texture(
        origin, axis_u, axis_v, image
    )


def value_noise(points_2d: np.ndarray, cell_m: float, seed: int) -> np.ndarray:
    """Smooth noise in [-1, 1] over the plane: bilinear interpolation of a hashed lattice."""
    scaled = points_2d / cell_m
    base = np.floor(scaled).astype(np.int64)
    frac = scaled - base
    frac = frac * frac * (3 - 2 * frac)  # smoothstep: no visible lattice creases

    def lattice(ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        h = (ix * 73856093) ^ (iy * 19349663) ^ (seed * 83492791)
        h = (h ^ (h >> 13)) * 1274126177
        return ((h & 0xFFFF) / 32767.5) - 1.0

    x0, y0 = base[:, 0], base[:, 1]
    v00, v10 = lattice(x0, y0), lattice(x0 + 1, y0)
    v01, v11 = lattice(x0, y0 + 1), lattice(x0 + 1, y0 + 1)
    fx, fy = frac[:, 0], frac[:, 1]
    return (v00 * (1 - fx) + v10 * fx) * (1 - fy) + (v01 * (1 - fx) + v11 * fx) * fy
