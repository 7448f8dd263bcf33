"""The size of a completed fruit: height, equatorial diameter, volume and mass, in metres.

All sizes are measured in the object frame's axes (+z = the fruit's axis, design brief Sec. 2)
but in world metres: a world-frame mesh is moved by the rigid part of T_world_object^-1 only
(p = R^T (x - t)), so the Sim(3) scale stays in the lengths (p = scale x the prior's shape).

- height: the extent of the mesh along +z, max p_z - min p_z.
- equatorial diameter: the largest Feret diameter of the mesh projected onto the plane
  perpendicular to +z, i.e. the largest distance between two parallel planes that contain
  the axis direction and touch the fruit on both sides. That is what a caliper whose jaws are
  held parallel to the axis reads at its widest orientation. It is at least the widest slice's
  width, and equal to it where the widest cross-sections of every direction lie in one
  plane (bodies of revolution, ellipsoids). Computed exactly on the mesh vertices: the convex
  hull of the projected vertices, then the largest distance between two hull vertices.
- volume: the volume the closed mesh encloses; a mesh that is not watertight has no enclosed
  volume, so its convex hull's is given instead (an upper bound) and `volume_watertight` says
  so.
- mass: volume x the species' density (kg/m^3), where the species definition has one.
- diameter range: filled in by the caller from its alternative fits (completer/size_spread.py);
  None when there was only one fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.geometry import sim3

# Pairwise distances of hull vertices are computed in blocks of this many rows (memory bound).
_PAIR_BLOCK = 1024


@dataclass(frozen=True)
class DiameterRange:
    """Equatorial diameters (m) of the `fits` fits that explain the data about equally well."""

    min_m: float
    max_m: float
    fits: int


@dataclass(frozen=True)
class FruitSize:
    """Size of one completed fruit; lengths in m, volume in m^3, mass in kg."""

    height_m: float
    equatorial_diameter_m: float
    volume_m3: float
    volume_watertight: bool  # False: volume_m3 is the convex hull's (the mesh was not closed)
    mass_kg: float | None = None  # None: the species definition has no density
    diameter_range: DiameterRange | None = None  # None: a single fit, no spread to report

    def to_json(self) -> dict:
        """The `size` object of result.json and fruits.json (docs/completer.md)."""
        spread = self.diameter_range
        return {
            "height_m": self.height_m,
            "equatorial_diameter_m": self.equatorial_diameter_m,
            "volume_m3": self.volume_m3,
            "volume_watertight": self.volume_watertight,
            "mass_kg": self.mass_kg,
            "diameter_range_m": None
            if spread is None
            else {"min": spread.min_m, "max": spread.max_m, "fits": spread.fits},
        }

    @classmethod
    def from_json(cls, document: dict) -> FruitSize:
        spread = document.get("diameter_range_m")
        return cls(
            height_m=float(document["height_m"]),
            equatorial_diameter_m=float(document["equatorial_diameter_m"]),
            volume_m3=float(document["volume_m3"]),
            volume_watertight=bool(document["volume_watertight"]),
            mass_kg=None if document.get("mass_kg") is None else float(document["mass_kg"]),
            diameter_range=None
            if spread is None
            else DiameterRange(float(spread["min"]), float(spread["max"]), int(spread["fits"])),
        )


def size_json(size: FruitSize | None) -> dict | None:
    """`size.to_json()`, or None for a fruit without a size (not completed)."""
    return None if size is None else size.to_json()


def vertices_in_object_axes(vertices_world: np.ndarray, T_world_object: np.ndarray) -> np.ndarray:
    """World vertices (N, 3) in the object frame's axes and origin, still in world metres."""
    _, R_world_object, t_world_object = sim3.split(T_world_object)
    offsets = np.asarray(vertices_world, dtype=np.float64) - t_world_object
    return offsets @ R_world_object  # rows: R^T (x - t)


def max_feret_diameter(points_2d: np.ndarray) -> float:
    """The largest distance between two of the points (N, 2): the largest Feret diameter."""
    from scipy.spatial import ConvexHull, QhullError

    points_2d = np.asarray(points_2d, dtype=np.float64).reshape(-1, 2)
    if len(points_2d) < 2:
        return 0.0
    try:
        candidates = points_2d[ConvexHull(points_2d).vertices]
    except QhullError:  # fewer than 3 points, or all on one line: every point is a candidate
        candidates = points_2d
    return _max_pairwise_distance(candidates)


def _max_pairwise_distance(points: np.ndarray) -> float:
    best = 0.0
    for start in range(0, len(points), _PAIR_BLOCK):
        block = points[start : start + _PAIR_BLOCK]
        squared = ((block[:, None, :] - points[None, :, :]) ** 2).sum(axis=-1)
        best = max(best, float(squared.max()))
    return float(np.sqrt(best))


def is_closed(faces: np.ndarray) -> bool:
    """Whether every edge of the triangles (F, 3) is shared by exactly two of them (trimesh's
    `is_watertight`, computed here without building a Trimesh and its caches)."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        return False
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    keys = edges[:, 0] * (int(faces.max()) + 1) + edges[:, 1]
    _, counts = np.unique(keys, return_counts=True)
    return bool(np.all(counts == 2))


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume of a closed mesh by the divergence theorem: the sum over the triangles of
    v0 . (v1 x v2) / 6 (positive for outward faces)."""
    triangles = np.asarray(vertices, dtype=np.float64)[np.asarray(faces).reshape(-1, 3)]
    # Relative to one vertex: the sum does not depend on the origin, the rounding does.
    triangles = triangles - triangles[0, 0]
    cross = np.cross(triangles[:, 1], triangles[:, 2])
    return float(np.einsum("ij,ij->", triangles[:, 0], cross) / 6.0)


def enclosed_volume(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, bool]:
    """(volume m^3, watertight) of a mesh: the enclosed volume of a closed mesh, else the
    convex hull's (an upper bound: an open mesh encloses nothing)."""
    import trimesh

    faces = np.asarray(faces).reshape(-1, 3)
    if len(faces) and is_closed(faces):
        return abs(signed_volume(vertices, faces)), True
    if len(vertices) < 4:
        return 0.0, False
    try:
        return float(trimesh.Trimesh(vertices, faces, process=False).convex_hull.volume), False
    except Exception:  # a flat vertex set has no hull (qhull refuses it): no volume
        return 0.0, False


def fruit_size(
    vertices_world: np.ndarray,
    faces: np.ndarray,
    T_world_object: np.ndarray,
    *,
    density_kg_m3: float | None = None,
    diameter_range: DiameterRange | None = None,
) -> FruitSize:
    """Height, equatorial diameter, volume (and mass) of a world-frame mesh whose object frame
    is T_world_object (module docstring: how each is defined)."""
    points = vertices_in_object_axes(vertices_world, T_world_object)
    if len(points) == 0:
        return FruitSize(0.0, 0.0, 0.0, False, None if density_kg_m3 is None else 0.0,
                         diameter_range)  # fmt: skip
    height = float(points[:, 2].max() - points[:, 2].min())
    diameter = max_feret_diameter(points[:, :2])
    volume, watertight = enclosed_volume(points, np.asarray(faces).reshape(-1, 3))
    mass = None if density_kg_m3 is None else volume * float(density_kg_m3)
    return FruitSize(height, diameter, volume, watertight, mass, diameter_range)


def equatorial_diameter(vertices_world: np.ndarray, T_world_object: np.ndarray) -> float:
    """The equatorial diameter alone (m): what the diameter range compares between fits."""
    points = vertices_in_object_axes(vertices_world, T_world_object)
    return max_feret_diameter(points[:, :2]) if len(points) else 0.0
