"""Metrics against hand-computed cases (design brief Sec. 3 definitions)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from fruitmap.errors import InvalidArgumentError
from fruitmap.evaluation import metrics

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def _sim3(scale: float, rotvec_deg=(0.0, 0.0, 0.0), t=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = scale * Rotation.from_rotvec(np.radians(rotvec_deg)).as_matrix()
    T[:3, 3] = t
    return T


@pytest.fixture(scope="module")
def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=5, radius=0.04)


def test_sample_surface_lies_on_mesh_and_is_uniform(sphere):
    points = metrics.sample_surface(sphere, 5000, np.random.default_rng(1))
    assert points.shape == (5000, 3)
    radii = np.linalg.norm(points, axis=1)
    assert np.all(radii <= 0.04 + 1e-9) and np.all(radii > 0.0399)
    # Uniform over the area: each hemisphere gets about half.
    assert abs(np.mean(points[:, 2] > 0) - 0.5) < 0.03
    # Accepts a (vertices, faces) pair too, and is deterministic for a seed.
    again = metrics.sample_surface((sphere.vertices, sphere.faces), 5000, np.random.default_rng(1))
    np.testing.assert_array_equal(points, again)


def test_identical_meshes_score_zero_and_full(sphere):
    points = metrics.sample_surface(sphere, 2000, np.random.default_rng(0))
    assert metrics.chamfer_distance_mm(points, points) == 0.0
    assert metrics.precision_recall_fscore(points, points) == (1.0, 1.0, 1.0)
    result = metrics.shape_metrics(sphere, sphere, rng=np.random.default_rng(0))
    # Two independent samplings of one surface: only the sampling floor, all within 5 mm.
    assert result["chamfer_mm"] < 0.6
    assert result["precision"] == result["recall"] == result["fscore"] == 1.0


def test_sphere_vs_sphere_two_mm_larger():
    small = trimesh.creation.icosphere(subdivisions=5, radius=0.040)
    large = trimesh.creation.icosphere(subdivisions=5, radius=0.042)
    result = metrics.shape_metrics(large, small, rng=np.random.default_rng(3))
    # The 2 mm radial gap is a lower bound; the sampling floor adds a little on top.
    assert 1.95 < result["chamfer_mm"] < 2.2
    assert result["fscore"] == 1.0
    tight = metrics.shape_metrics(
        large, small, n_points=5000, rng=np.random.default_rng(3), threshold_m=0.001
    )
    assert tight["precision"] == tight["recall"] == tight["fscore"] == 0.0


def test_chamfer_hand_computed_points():
    pred = np.array([[0.0, 0.0, 0.0], [0.010, 0.0, 0.0]])
    gt = np.array([[0.0, 0.0, 0.0]])
    # pred->gt: mean(0, 10 mm) = 5 mm; gt->pred: 0 mm; chamfer = 2.5 mm.
    assert metrics.chamfer_distance_mm(pred, gt) == pytest.approx(2.5)
    precision, recall, fscore = metrics.precision_recall_fscore(pred, gt, threshold_m=0.005)
    assert (precision, recall) == (0.5, 1.0)
    assert fscore == pytest.approx(2 * 0.5 / 1.5)


def test_rotation_error_is_angle_between_z_axes():
    T_gt = _sim3(1.0)
    assert metrics.rotation_error_deg(_sim3(1.3, (0, 30, 0)), T_gt) == pytest.approx(30.0)
    # A rotation about +z leaves the peduncle axis in place: no error.
    assert metrics.rotation_error_deg(_sim3(0.8, (0, 0, 70)), T_gt) == pytest.approx(0.0, abs=1e-6)
    assert metrics.rotation_error_deg(_sim3(1.0, (180, 0, 0)), T_gt) == pytest.approx(180.0)
    tilted = _sim3(1.1, (20, 0, 0))
    assert metrics.rotation_error_deg(_sim3(0.9, (-25, 0, 0)), tilted) == pytest.approx(45.0)


def test_translation_scale_and_volume_errors():
    T_gt = _sim3(1.0, t=(1.0, 2.0, 3.0))
    T_pred = _sim3(1.2, (10, 0, 0), t=(1.003, 2.004, 3.0))
    assert metrics.translation_error_mm(T_pred, T_gt) == pytest.approx(5.0)
    assert metrics.scale_of(T_pred) == pytest.approx(1.2)
    assert metrics.scale_error(T_pred, T_gt) == pytest.approx(0.2)
    assert metrics.scale_error(0.9, 1.0) == pytest.approx(0.1)
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    bigger = trimesh.creation.box(extents=(0.1, 0.1, 0.2))
    assert metrics.mesh_volume_m3(box) == pytest.approx(1e-3)
    assert metrics.volume_error(bigger, box) == pytest.approx(1.0)


def test_volume_rejects_open_mesh():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    open_box = (box.vertices, box.faces[:-1])
    with pytest.raises(InvalidArgumentError, match="watertight"):
        metrics.mesh_volume_m3(open_box)


def test_match_fruits_is_one_to_one_and_gated():
    gt = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    pred = np.array([[0.102, 0, 0], [0.004, 0, 0], [0.5, 0, 0], [0.06, 0, 0]])
    pairs = metrics.match_fruits(pred, gt, max_distance_m=0.03)
    assert pairs == [(0, 1), (1, 0)]
    # Greedy nearest would give gt 0 to pred 0 here; the assignment maximises matches instead.
    pairs = metrics.match_fruits([[0.0, 0, 0], [0.025, 0, 0]], [[0.02, 0, 0], [-0.02, 0, 0]], 0.03)
    assert pairs == [(0, 1), (1, 0)]
    assert metrics.match_fruits(np.zeros((0, 3)), gt, 0.03) == []


@pytest.mark.parametrize(
    "call",
    [
        lambda: metrics.chamfer_distance_mm(np.zeros((0, 3)), np.zeros((3, 3))),
        lambda: metrics.chamfer_distance_mm(np.zeros((4, 2)), np.zeros((3, 3))),
        lambda: metrics.precision_recall_fscore(np.full((2, 3), np.nan), np.zeros((3, 3))),
        lambda: metrics.precision_recall_fscore(np.zeros((2, 3)), np.zeros((3, 3)), -1.0),
        lambda: metrics.sample_surface("not a mesh", 10),
        lambda: metrics.sample_surface(trimesh.creation.box(), 0),
        lambda: metrics.rotation_error_deg(np.eye(3), np.eye(4)),
        lambda: metrics.rotation_error_deg(np.diag([1.0, 1.0, -1.0, 1.0]), np.eye(4)),
        lambda: metrics.scale_error(-1.0, 1.0),
        lambda: metrics.match_fruits(np.zeros((1, 3)), np.zeros((1, 3)), 0.0),
    ],
)
def test_bad_input_raises_typed_error(call):
    with pytest.raises(InvalidArgumentError):
        call()
