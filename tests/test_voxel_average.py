"""voxel_downsample: one mean per occupied voxel, in voxel order, unchanged on its own output."""

from __future__ import annotations

import numpy as np
import pytest

from fruitmap.geometry.voxel_average import voxel_downsample

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def _row_wise_reference(points: np.ndarray, voxel_m: float) -> np.ndarray:
    keys = np.floor(points / voxel_m).astype(np.int64)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    return np.array([points[inverse == i].mean(axis=0) for i in range(len(unique))])


def test_keeps_one_mean_per_voxel():
    points = np.array([[0.0001, 0, 0], [0.0019, 0, 0], [0.0101, 0, 0]])
    out = voxel_downsample(points, 0.003)
    np.testing.assert_allclose(out[:, 0], [0.001, 0.0101])


def test_matches_a_row_wise_reference_including_negative_coordinates():
    rng = np.random.default_rng(3)
    points = rng.normal(scale=0.02, size=(3000, 3)) + np.array([-0.4, 1.2, -0.05])
    np.testing.assert_allclose(
        voxel_downsample(points, 0.003), _row_wise_reference(points, 0.003), rtol=0, atol=1e-15
    )


def test_its_own_output_comes_back_unchanged():
    rng = np.random.default_rng(4)
    once = voxel_downsample(rng.normal(scale=0.03, size=(20000, 3)), 0.003)
    np.testing.assert_array_equal(voxel_downsample(once, 0.003), once)


def test_far_outliers_take_the_general_path_with_the_same_result():
    rng = np.random.default_rng(5)
    points = np.vstack([rng.normal(scale=0.02, size=(500, 3)), [[4e15, -4e15, 3e15]]])
    out = voxel_downsample(points, 0.003)
    np.testing.assert_allclose(out, _row_wise_reference(points, 0.003), rtol=1e-12, atol=1e-15)
    assert len(out) == len(np.unique(np.floor(points / 0.003), axis=0))


def test_empty_input_gives_no_points():
    assert voxel_downsample(np.zeros((0, 3)), 0.003).shape == (0, 3)
