"""SDF training samples: signs and distances against analytic shapes, counts, containment."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.sdf_samples import sample_in_sphere, sample_sdf, signed_distance
from fruitmap.shapes import generate_fruit

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

SPHERE_RADIUS_M = 0.04
BOX_EXTENTS_M = np.array([0.06, 0.04, 0.03])


@pytest.fixture(scope="module")
def fine_sphere() -> trimesh.Trimesh:
    # 20480 faces: the facets deviate from the true sphere by ~10 micrometres.
    return trimesh.creation.icosphere(subdivisions=5, radius=SPHERE_RADIUS_M)


def _box_sdf(points: np.ndarray) -> np.ndarray:
    q = np.abs(points) - BOX_EXTENTS_M / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside


def test_sphere_sdf_matches_analytic(fine_sphere):
    points, sdf = sample_sdf(
        fine_sphere, n_surface=4000, n_uniform=4000, radius_m=0.06, rng=np.random.default_rng(0)
    )
    truth = np.linalg.norm(points.astype(np.float64), axis=1) - SPHERE_RADIUS_M
    assert np.abs(sdf - truth).max() < 0.5e-3
    # Inside is negative: every point well inside the sphere has a negative SDF, and vice versa.
    assert np.all(sdf[truth < -1e-4] < 0.0)
    assert np.all(sdf[truth > 1e-4] > 0.0)


def test_box_sdf_matches_analytic():
    box = trimesh.creation.box(extents=BOX_EXTENTS_M)
    points, sdf = sample_sdf(
        box, n_surface=3000, n_uniform=3000, radius_m=0.05, rng=np.random.default_rng(1)
    )
    truth = _box_sdf(points.astype(np.float64))
    assert np.abs(sdf - truth).max() < 0.5e-3
    assert np.all(np.sign(sdf[np.abs(truth) > 1e-4]) == np.sign(truth[np.abs(truth) > 1e-4]))


def test_counts_dtypes_and_sphere_containment(fine_sphere):
    radius_m = 0.05
    points, sdf = sample_sdf(
        fine_sphere, n_surface=1001, n_uniform=500, radius_m=radius_m, rng=np.random.default_rng(2)
    )
    assert points.shape == (1501, 3) and sdf.shape == (1501,)
    assert points.dtype == np.float32 and sdf.dtype == np.float32
    uniform = points[1001:]
    assert np.linalg.norm(uniform, axis=1).max() <= radius_m * (1 + 1e-6)
    # Near-surface points stay within a few coarse sigmas of the surface.
    assert np.abs(sdf[:1001]).max() < 5 * 0.0025


def test_near_surface_scales_follow_sigmas(fine_sphere):
    _, sdf = sample_sdf(
        fine_sphere,
        n_surface=4000,
        n_uniform=0,
        radius_m=0.05,
        rng=np.random.default_rng(3),
        surface_sigmas_m=(0.004, 0.0004),
    )
    coarse, fine = np.abs(sdf[:2000]), np.abs(sdf[2000:])
    # |N(0, s)| has median 0.674 s along the normal; isotropic offsets project to about as much.
    assert 0.4 * 0.004 < np.median(coarse) < 0.9 * 0.004
    assert 0.4 * 0.0004 < np.median(fine) < 0.9 * 0.0004


def test_uniform_in_ball_volume_fraction():
    points = sample_in_sphere(20000, 1.0, np.random.default_rng(4))
    # Half the ball's volume lies inside radius 0.5^(1/3) = 0.794.
    inner = np.mean(np.linalg.norm(points, axis=1) < 0.5 ** (1 / 3))
    assert abs(inner - 0.5) < 0.02


def test_deterministic_for_seeded_rng():
    mesh = generate_fruit("strawberry", 7)
    first = sample_sdf(
        mesh, n_surface=500, n_uniform=200, radius_m=0.04, rng=np.random.default_rng(9)
    )
    again = sample_sdf(
        mesh, n_surface=500, n_uniform=200, radius_m=0.04, rng=np.random.default_rng(9)
    )
    other = sample_sdf(
        mesh, n_surface=500, n_uniform=200, radius_m=0.04, rng=np.random.default_rng(8)
    )
    assert np.array_equal(first[0], again[0]) and np.array_equal(first[1], again[1])
    assert not np.array_equal(first[0], other[0])


def test_procedural_fruit_sign_of_centre_and_far_point():
    mesh = generate_fruit("sweet_pepper", 3)
    sdf = signed_distance(mesh, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.079]]))
    assert sdf[0] < -0.01 and sdf[1] > 0.0


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"n_surface": -1, "n_uniform": 10, "radius_m": 0.1}, "BAD_SAMPLE_COUNT"),
        ({"n_surface": 0, "n_uniform": 0, "radius_m": 0.1}, "BAD_SAMPLE_COUNT"),
        ({"n_surface": 10, "n_uniform": 10, "radius_m": 0.01}, "MESH_OUTSIDE_SAMPLING_SPHERE"),
        (
            {"n_surface": 10, "n_uniform": 10, "radius_m": 0.1, "surface_sigmas_m": (0.0,)},
            "BAD_SIGMA",
        ),
    ],
)
def test_bad_arguments_are_rejected(fine_sphere, kwargs, reason):
    with pytest.raises(InvalidArgumentError) as error:
        sample_sdf(fine_sphere, rng=np.random.default_rng(0), **kwargs)
    assert error.value.reason == reason


def test_open_mesh_is_rejected(fine_sphere):
    open_mesh = fine_sphere.copy()
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) > 10)
    with pytest.raises(InvalidArgumentError) as error:
        sample_sdf(
            open_mesh, n_surface=10, n_uniform=10, radius_m=0.1, rng=np.random.default_rng(0)
        )
    assert error.value.reason == "MESH_NOT_WATERTIGHT"
