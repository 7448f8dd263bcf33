"""The object frame of a scanned fruit: which way is +z, and the bounding-box centre as origin.

Automatic axis rule (used when the caller does not name the up axis), measured on the surface
(face centroids weighted by face area, so it does not depend on how the scan was triangulated):

1. Skew: +z is the unit direction u that maximises the third central moment
   m3(u) = E[((p - mean) . u)^3] / rms^3, negated. A fruit that is wide at one end and narrows to
   the other has its surface crowded at the wide end and a long tail towards the narrow end, so
   -argmax m3 points to the wide end. Sweet peppers (lobe shoulders) and strawberries (calyx
   shoulders) are widest at the peduncle end, so this puts the peduncle at +z. It is WRONG for
   fruit whose stem sits at the narrow end (pears): pass `stem_end="narrow"` or an up axis there.
2. Elongation override: when the solid is clearly elongated (inertia moments I1 < I2 <= I3 with
   (I2 - I1) / I3 >= ELONGATED_CONFIDENCE), the long principal axis is the body axis more surely
   than the skew (a bent or lopsided fruit skews sideways); the skew only picks its sign.
3. The remaining rotation about z puts x on the longer remaining principal axis (sign towards the
   side of the centre of mass), so the result is deterministic.

Round fruit (apple, orange, plum) have little skew and nearly equal moments: the axis is then a
guess. `axis_confidence` is the skewness m3 along the chosen axis; below
`AMBIGUOUS_AXIS_CONFIDENCE` the importer logs a warning and the caller should name the up axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.shapes.radial_mesh import unit_directions

# Surface skewness below which the up direction is not resolved by the shape (measured: the
# round YCB scans have 0.007 to 0.024; procedural peppers and strawberries mostly > 0.03).
AMBIGUOUS_AXIS_CONFIDENCE = 0.03
# Relative inertia gap above which the fruit is clearly elongated (YCB pear 0.39, banana 0.87).
ELONGATED_CONFIDENCE = 0.3

_NAMED_AXES = {
    "x": (0, 1.0),
    "y": (1, 1.0),
    "z": (2, 1.0),
    "-x": (0, -1.0),
    "-y": (1, -1.0),
    "-z": (2, -1.0),
}


@dataclass(frozen=True)
class ScanFrame:
    """Where the object frame lies in the scan: T_object_scan and how the axis was found."""

    T_object_scan: np.ndarray
    axis_source: str  # "given", "skew" or "inertia"
    axis_confidence: float  # surface skewness along +z; 1 for a given axis


def named_axis(up_axis: str) -> np.ndarray:
    """The unit vector of an axis name like "z" or "-y" (InvalidArgumentError otherwise)."""
    try:
        index, sign = _NAMED_AXES[up_axis.strip().lower()]
    except KeyError:
        raise InvalidArgumentError(
            f"up_axis must be one of {', '.join(_NAMED_AXES)}, got {up_axis!r}",
            reason="BAD_UP_AXIS",
        ) from None
    axis = np.zeros(3)
    axis[index] = sign
    return axis


def _heavier_side(mesh: trimesh.Trimesh, axis: np.ndarray) -> float:
    """+1 if the centre of mass lies on the +axis side of the bounding-box centre along axis."""
    heights = mesh.vertices @ axis
    middle = 0.5 * (heights.min() + heights.max())
    return 1.0 if float(mesh.center_mass @ axis) >= middle else -1.0


def _third_moments(mesh: trimesh.Trimesh) -> np.ndarray:
    """Tensor T_ijk = E[p_i p_j p_k] of the face centroids p (area-weighted, centred, divided by
    their RMS radius): the skewness along u is then a cubic form in u, cheap for any u."""
    weights = mesh.area_faces / mesh.area
    points = mesh.triangles_center - weights @ mesh.triangles_center
    points = points / np.sqrt(weights @ (points**2).sum(axis=1))
    return np.einsum("n,ni,nj,nk->ijk", weights, points, points, points)


def _skewness(moments: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Minus the third moment along u (..., 3): positive when the surface crowds at the +u end."""
    return -np.einsum("ijk,...i,...j,...k->...", moments, u, u, u)


def _max_skew_direction(moments: np.ndarray) -> np.ndarray:
    """The unit u maximising the skewness: best of 2562 directions (about 4 degrees apart), then
    refined by the higher-order power iteration u <- grad / |grad| (kept while it improves)."""
    directions, _ = unit_directions()
    u = directions[np.argmax(_skewness(moments, directions))]
    for _ in range(30):
        gradient = -np.einsum("ijk,j,k->i", moments, u, u)
        candidate = gradient / np.linalg.norm(gradient)
        if _skewness(moments, candidate) <= _skewness(moments, u):
            break
        u = candidate
    return u


def _automatic_up(mesh: trimesh.Trimesh) -> tuple[np.ndarray, str]:
    third = _third_moments(mesh)
    moments = np.asarray(mesh.principal_inertia_components, dtype=np.float64)
    order = np.argsort(moments)
    i1, i2, i3 = moments[order]
    if (i2 - i1) / i3 >= ELONGATED_CONFIDENCE:
        axis = np.asarray(mesh.principal_inertia_vectors, dtype=np.float64)[order[0]]
        axis = axis / np.linalg.norm(axis)
        return (axis if _skewness(third, axis) >= 0.0 else -axis), "inertia"
    return _max_skew_direction(third), "skew"


def _rotation_up(up: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """Rows x, y, z of a rotation whose z is `up`; x along the longer remaining principal axis."""
    moments, vectors = mesh.principal_inertia_components, mesh.principal_inertia_vectors
    # Principal axis least parallel to up with the smallest moment: the longest remaining extent.
    order = np.argsort(moments)
    candidates = [vectors[i] for i in order if abs(vectors[i] @ up) < 0.9]
    x = candidates[0] - (candidates[0] @ up) * up
    x /= np.linalg.norm(x)
    x *= _heavier_side(mesh, x)
    return np.stack([x, np.cross(up, x), up])


def find_scan_frame(
    mesh: trimesh.Trimesh, up_axis: str | None = None, stem_end: str = "wide"
) -> ScanFrame:
    """The object frame of watertight `mesh` (scan frame, metres); see the module rule."""
    if stem_end not in ("wide", "narrow"):
        raise InvalidArgumentError(
            f"stem_end must be 'wide' or 'narrow', got {stem_end!r}", reason="BAD_STEM_END"
        )
    if up_axis is not None:
        up, source, confidence = named_axis(up_axis), "given", 1.0
    else:
        up, source = _automatic_up(mesh)
        confidence = float(_skewness(_third_moments(mesh), up))
        if stem_end == "narrow":
            up = -up
    R_object_scan = _rotation_up(up, mesh)
    rotated = mesh.vertices @ R_object_scan.T
    T_object_scan = np.eye(4)
    T_object_scan[:3, :3] = R_object_scan
    T_object_scan[:3, 3] = -0.5 * (rotated.min(axis=0) + rotated.max(axis=0))
    return ScanFrame(T_object_scan, source, confidence)


def to_object_frame(mesh: trimesh.Trimesh, R_object_scan: np.ndarray) -> trimesh.Trimesh:
    """A copy of `mesh` rotated by R_object_scan and shifted so its bounding-box centre is 0."""
    vertices = np.asarray(mesh.vertices) @ np.asarray(R_object_scan).T
    vertices -= 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    return trimesh.Trimesh(vertices=vertices, faces=np.array(mesh.faces), process=False)
