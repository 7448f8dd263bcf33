"""Initialisation: 3 mm density, DBSCAN clean-up, centre away from the cameras, tilt hypotheses."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fruitmap.completer.initialisation import (
    MAX_CLEANUP_POINTS,
    at_submap_density,
    initial_guess,
    largest_cluster,
    tilt_hypotheses,
)
from fruitmap.errors import FittingError
from fruitmap.priors.prior import load_prior

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def _hemisphere(rng: np.random.Generator, centre, radius: float, n: int) -> np.ndarray:
    """Points on the half of a sphere that faces -y (a camera in the aisle at y < 0)."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[:, 1] = -np.abs(d[:, 1])
    return np.asarray(centre) + radius * d


def test_largest_cluster_drops_outliers_and_a_smaller_blob() -> None:
    rng = np.random.default_rng(0)
    fruit = _hemisphere(rng, [0, 0, 1], 0.04, 3000)
    leaf = _hemisphere(rng, [0.2, 0, 1], 0.01, 200)
    noise = rng.uniform(-1, 1, size=(20, 3)) + np.array([0.0, 0.0, 3.0])
    keep = largest_cluster(np.vstack([fruit, leaf, noise]))
    assert set(keep) == set(range(3000))


def test_dense_raw_points_come_to_the_submap_density() -> None:
    rng = np.random.default_rng(2)
    raw = _hemisphere(rng, [0, 0, 1], 0.04, 200_000)  # ~0.2 mm apart
    points = at_submap_density(raw, rng)
    # A 4 cm hemisphere (~100 cm^2) at 3 mm: a few thousand voxel means, all on the surface.
    assert 800 < len(points) < 3000
    np.testing.assert_allclose(np.linalg.norm(points - [0, 0, 1], axis=1), 0.04, atol=0.002)
    spacing = cKDTree(points).query(points, k=2)[0][:, 1]
    assert np.median(spacing) > 0.0015
    # Submap-density points (one mean per 3 mm voxel) come back unchanged.
    np.testing.assert_array_equal(at_submap_density(points, rng), points)


def test_points_over_a_large_volume_are_capped_and_keep_the_fruit() -> None:
    rng = np.random.default_rng(3)
    fruit = _hemisphere(rng, [0, 0, 1], 0.04, 3000)
    clutter = rng.uniform(-0.5, 0.5, size=(60_000, 3)) + np.array([0, 0, 1])  # sparse: > 1 cm apart
    points = at_submap_density(np.vstack([fruit, clutter]), rng)
    assert len(points) == MAX_CLEANUP_POINTS
    kept = points[largest_cluster(points)]
    on_fruit = np.abs(np.linalg.norm(kept - [0, 0, 1], axis=1) - 0.04) < 0.003
    # The cluster is the fruit's (a third of its voxels survive the cap), plus the odd clutter
    # point within 1 cm of it.
    assert on_fruit.sum() > 300 and on_fruit.mean() > 0.9


def test_no_cluster_is_a_fitting_error() -> None:
    with pytest.raises(FittingError):
        largest_cluster(np.arange(30, dtype=float).reshape(10, 3))


def test_centre_is_pushed_away_from_the_camera() -> None:
    prior = load_prior("sweet_pepper")
    rng = np.random.default_rng(1)
    centre = np.array([0.1, 0.0, 1.2])
    points = _hemisphere(rng, centre, 0.04, 3000)
    guess = initial_guess(points, np.array([[0.1, -0.5, 1.2]]), prior)
    estimated = guess.T_world_object[:3, 3]
    # The visible half alone has its box centre 2 cm in front of the true centre.
    assert abs(estimated[1] - centre[1]) < 0.006
    assert np.linalg.norm(estimated[[0, 2]] - centre[[0, 2]]) < 0.004
    np.testing.assert_allclose(guess.view_direction, [0, 1, 0], atol=5e-3)
    np.testing.assert_allclose(guess.latent, prior.latent_mean)


def test_tilt_hypotheses_are_rotations_tilted_as_asked() -> None:
    rotations = tilt_hypotheses(np.array([0.0, 1.0, 0.0]), 5, tilt_deg=30.0)
    assert len(rotations) == 5
    np.testing.assert_allclose(rotations[0], np.eye(3))
    for R in rotations:
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    tilts = [np.degrees(np.arccos(R[2, 2])) for R in rotations[1:]]
    np.testing.assert_allclose(tilts, 30.0, atol=1e-9)
    # The first tilted one leans +z towards the viewing direction (away from the camera).
    assert rotations[1][1, 2] > 0.4
