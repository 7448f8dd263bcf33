"""Shape and pose metrics of completed fruits, as defined in the design brief (Sec. 3).

Pure functions on numpy arrays and trimesh meshes; used by `eval`, the benchmarks and the tests.
Definitions follow the paper's evaluation (Sec. IV) and its reference code:

- chamfer distance: 0.5 * (mean nearest-neighbour distance pred -> gt + mean gt -> pred),
  NOT squared, reported in mm;
- precision / recall / F-score at a distance threshold (default 5 mm), with the prediction sampled
  to as many surface points as the ground truth;
- rotation error: angle between the object +z axes (the peduncle direction) in the world;
- translation error: distance between the object-frame origins (bounding-box centres).

Points and transforms are in metres; `T_world_object` is a 4x4 Sim(3) whose rotation block is
scale x R.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from fruitmap.errors import InvalidArgumentError

# Surface samples of the ground-truth mesh in `shape_metrics` (the prediction gets as many).
# Sampling alone leaves a floor: two samplings of one 4 cm sphere score about 0.50 mm chamfer at
# 20 000 points (0.71 mm at 10 000), so we take 20 000 to keep that floor well below the errors.
DEFAULT_SAMPLE_POINTS = 20_000
DEFAULT_THRESHOLD_M = 0.005


def _mesh_arrays(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V,3) float64, faces (F,3) int64) of a trimesh.Trimesh or a (V, F) pair."""
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        vertices, faces = mesh.vertices, mesh.faces
    elif isinstance(mesh, (tuple, list)) and len(mesh) == 2:
        vertices, faces = mesh
    else:
        raise InvalidArgumentError(
            f"expected a trimesh.Trimesh or a (vertices, faces) pair, got {type(mesh).__name__}",
            reason="INVALID_MESH",
        )
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise InvalidArgumentError(
            f"mesh arrays must be (V,3) and (F,3), got {vertices.shape} and {faces.shape}",
            reason="INVALID_MESH",
        )
    if len(faces) == 0:
        raise InvalidArgumentError("mesh has no faces", reason="EMPTY_MESH")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InvalidArgumentError("mesh faces index missing vertices", reason="INVALID_MESH")
    return vertices, faces


def _points(points: Any, name: str) -> np.ndarray:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidArgumentError(f"{name} must be (N,3), got {array.shape}", reason="BAD_POINTS")
    if len(array) == 0:
        raise InvalidArgumentError(f"{name} is empty", reason="EMPTY_POINTS")
    if not np.isfinite(array).all():
        raise InvalidArgumentError(f"{name} holds NaN or inf", reason="BAD_POINTS")
    return array


def _transform(T: Any, name: str) -> np.ndarray:
    array = np.asarray(T, dtype=np.float64)
    if array.shape != (4, 4) or not np.isfinite(array).all():
        raise InvalidArgumentError(f"{name} must be a finite 4x4 matrix", reason="BAD_TRANSFORM")
    return array


def sample_surface(mesh: Any, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """`n` points uniformly distributed over the surface of `mesh` (area-weighted triangles)."""
    if n <= 0:
        raise InvalidArgumentError(f"n must be positive, got {n}", reason="BAD_SAMPLE_COUNT")
    rng = rng if rng is not None else np.random.default_rng(0)
    vertices, faces = _mesh_arrays(mesh)
    triangles = vertices[faces]
    areas = 0.5 * np.linalg.norm(
        np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1
    )
    total = areas.sum()
    if not np.isfinite(total) or total <= 0:
        raise InvalidArgumentError("mesh has zero surface area", reason="EMPTY_MESH")
    chosen = rng.choice(len(faces), size=n, p=areas / total)
    # Uniform barycentric coordinates: fold the unit square onto the triangle.
    u, v = rng.random(n), rng.random(n)
    outside = u + v > 1.0
    u[outside], v[outside] = 1.0 - u[outside], 1.0 - v[outside]
    a, b, c = triangles[chosen, 0], triangles[chosen, 1], triangles[chosen, 2]
    return a + u[:, None] * (b - a) + v[:, None] * (c - a)


def _nn_distances(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    return cKDTree(target).query(source, k=1)[0]


def chamfer_distance_mm(pred_points: Any, gt_points: Any) -> float:
    """0.5 * (mean NN distance pred->gt + mean NN distance gt->pred), metres in, mm out."""
    pred = _points(pred_points, "pred_points")
    gt = _points(gt_points, "gt_points")
    return float(500.0 * (_nn_distances(pred, gt).mean() + _nn_distances(gt, pred).mean()))


def precision_recall_fscore(
    pred_points: Any, gt_points: Any, threshold_m: float = DEFAULT_THRESHOLD_M
) -> tuple[float, float, float]:
    """Fractions in [0, 1]: predicted points within `threshold_m` of the ground truth (precision),
    ground-truth points within it of the prediction (recall), and their harmonic mean (F-score)."""
    if not threshold_m > 0:
        raise InvalidArgumentError(f"threshold_m must be > 0, got {threshold_m}", reason="BAD_ARG")
    pred = _points(pred_points, "pred_points")
    gt = _points(gt_points, "gt_points")
    precision = float(np.mean(_nn_distances(pred, gt) < threshold_m))
    recall = float(np.mean(_nn_distances(gt, pred) < threshold_m))
    denominator = precision + recall
    fscore = 2.0 * precision * recall / denominator if denominator > 0 else 0.0
    return precision, recall, fscore


def shape_metrics(
    pred_mesh: Any,
    gt_mesh: Any,
    n_points: int = DEFAULT_SAMPLE_POINTS,
    rng: np.random.Generator | None = None,
    threshold_m: float = DEFAULT_THRESHOLD_M,
) -> dict[str, float]:
    """Chamfer (mm), precision, recall and F-score of two meshes in the same frame.

    The ground truth is sampled with `n_points` uniform surface points (default 20 000) and the
    prediction with exactly as many, as in the paper's evaluation.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    gt_points = sample_surface(gt_mesh, n_points, rng)
    pred_points = sample_surface(pred_mesh, len(gt_points), rng)
    precision, recall, fscore = precision_recall_fscore(pred_points, gt_points, threshold_m)
    return {
        "chamfer_mm": chamfer_distance_mm(pred_points, gt_points),
        "precision": precision,
        "recall": recall,
        "fscore": fscore,
    }


def scale_of(T_world_object: Any) -> float:
    """Uniform scale of a Sim(3): cube root of the determinant of its rotation block."""
    T = _transform(T_world_object, "T_world_object")
    determinant = np.linalg.det(T[:3, :3])
    if not determinant > 0:
        raise InvalidArgumentError(
            "T_world_object rotation block must have a positive determinant", reason="BAD_TRANSFORM"
        )
    return float(np.cbrt(determinant))


def rotation_error_deg(T_world_object_pred: Any, T_world_object_gt: Any) -> float:
    """Angle in degrees between the object +z axes (peduncle directions) in the world frame."""
    axes = []
    for T, name in ((T_world_object_pred, "pred"), (T_world_object_gt, "gt")):
        T = _transform(T, f"T_world_object_{name}")
        z_axis = T[:3, 2] / scale_of(T)
        axes.append(z_axis / np.linalg.norm(z_axis))
    return float(np.degrees(np.arccos(np.clip(np.dot(axes[0], axes[1]), -1.0, 1.0))))


def translation_error_mm(T_world_object_pred: Any, T_world_object_gt: Any) -> float:
    """Distance in mm between the object-frame origins (bounding-box centres)."""
    pred = _transform(T_world_object_pred, "T_world_object_pred")
    gt = _transform(T_world_object_gt, "T_world_object_gt")
    return float(1000.0 * np.linalg.norm(pred[:3, 3] - gt[:3, 3]))


def _scale_value(value: Any, name: str) -> float:
    array = np.asarray(value, dtype=np.float64)
    if array.shape == (4, 4):
        return scale_of(array)
    if array.shape != () or not np.isfinite(array) or array <= 0:
        raise InvalidArgumentError(
            f"{name} must be a positive scale or a 4x4 Sim(3)", reason="BAD_SCALE"
        )
    return float(array)


def scale_error(scale_pred: Any, scale_gt: Any) -> float:
    """Relative scale error |s_pred - s_gt| / s_gt; each argument a scale or a 4x4 Sim(3)."""
    pred = _scale_value(scale_pred, "scale_pred")
    gt = _scale_value(scale_gt, "scale_gt")
    return abs(pred - gt) / gt


def mesh_volume_m3(mesh: Any) -> float:
    """Enclosed volume of a closed triangle mesh (divergence theorem); raises if it is open."""
    vertices, faces = _mesh_arrays(mesh)
    # Closed (watertight) means every undirected edge is shared by exactly two faces.
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    if not np.all(counts == 2):
        raise InvalidArgumentError(
            "volume needs a watertight mesh; this one has open or non-manifold edges",
            reason="MESH_NOT_WATERTIGHT",
        )
    triangles = vertices[faces]
    signed = np.einsum("ij,ij->i", triangles[:, 0], np.cross(triangles[:, 1], triangles[:, 2]))
    return float(abs(signed.sum()) / 6.0)


def volume_error(pred_mesh: Any, gt_mesh: Any) -> float:
    """Relative volume error |V_pred - V_gt| / V_gt of two watertight meshes."""
    gt_volume = mesh_volume_m3(gt_mesh)
    if gt_volume <= 0:
        raise InvalidArgumentError("ground-truth mesh encloses no volume", reason="EMPTY_MESH")
    return abs(mesh_volume_m3(pred_mesh) - gt_volume) / gt_volume


def match_fruits(
    pred_centres: Any, gt_centres: Any, max_distance_m: float
) -> list[tuple[int, int]]:
    """One-to-one matching of predicted to ground-truth fruits by centre distance.

    Hungarian assignment (minimum total distance) over the pairs closer than `max_distance_m`;
    pairs farther apart are never matched. Returns (pred_idx, gt_idx) sorted by pred_idx.
    """
    if not max_distance_m > 0:
        raise InvalidArgumentError("max_distance_m must be > 0", reason="BAD_ARG")
    pred = np.asarray(pred_centres, dtype=np.float64).reshape(-1, 3)
    gt = np.asarray(gt_centres, dtype=np.float64).reshape(-1, 3)
    if len(pred) == 0 or len(gt) == 0:
        return []
    if not (np.isfinite(pred).all() and np.isfinite(gt).all()):
        raise InvalidArgumentError("fruit centres hold NaN or inf", reason="BAD_POINTS")
    distances = np.linalg.norm(pred[:, None, :] - gt[None, :, :], axis=2)
    # Gated pairs get a cost above any sum of allowed ones, so they are chosen only when forced
    # and then dropped below.
    gated_cost = max_distance_m * (len(pred) + len(gt) + 1)
    cost = np.where(distances <= max_distance_m, distances, gated_cost)
    rows, cols = linear_sum_assignment(cost)
    pairs = [
        (int(r), int(c))
        for r, c in zip(rows, cols, strict=True)
        if distances[r, c] <= max_distance_m
    ]
    return sorted(pairs)
