"""View crops: the padded mask box, intrinsics that follow the crop, and the sequence reader."""

from __future__ import annotations

import json

import numpy as np
import pytest
from completer_fixtures import SPHERE_CENTRE, write_sphere_sequence

from fruitmap.errors import InvalidArgumentError, NotFoundError
from fruitmap.view_crops import MIN_PADDING_PX, crop_view, padding_px, views_from_sequence

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def _project(K, T_world_camera, point):
    camera = np.linalg.inv(T_world_camera) @ np.append(point, 1.0)
    pixel = K @ camera[:3]
    return pixel[:2] / pixel[2], camera[2]


def test_crop_keeps_projection_and_depth():
    rng = np.random.default_rng(1)
    K = np.array([[500.0, 0, 320.0], [0, 510.0, 240.0], [0, 0, 1]])
    T_world_camera = np.eye(4)
    T_world_camera[:3, 3] = [0.1, -0.2, 0.0]
    depth = rng.uniform(0.3, 1.0, (480, 640)).astype(np.float32)
    mask = np.zeros((480, 640), bool)
    mask[200:260, 300:340] = True
    view = crop_view(K, T_world_camera, depth, mask)
    pad = padding_px(40, 60)
    assert pad == max(MIN_PADDING_PX, 15)
    assert view.mask.shape == (60 + 2 * pad, 40 + 2 * pad)
    assert view.mask.sum() == mask.sum()
    # A world point projects to crop pixel = full pixel - offset, with the same depth there.
    point = T_world_camera[:3, 3] + np.array([0.01, 0.02, 0.6])
    full, z = _project(K, T_world_camera, point)
    cropped, z_crop = _project(view.K, view.T_world_camera, point)
    np.testing.assert_allclose(full - cropped, [300 - pad, 200 - pad])
    assert z == pytest.approx(z_crop)
    u, v = np.floor(cropped).astype(int)
    assert view.depth_m[v, u] == depth[v + 200 - pad, u + 300 - pad]


def test_crop_is_clipped_at_the_image_border():
    K = np.array([[500.0, 0, 32.0], [0, 500.0, 24.0], [0, 0, 1]])
    mask = np.zeros((48, 64), bool)
    mask[0:5, 60:64] = True
    view = crop_view(K, np.eye(4), np.ones((48, 64), np.float32), mask, padding=10)
    assert view.mask.shape == (15, 14)
    np.testing.assert_allclose(view.K[:2, 2], [32.0 - 50, 24.0])


def test_crop_rejects_empty_and_mismatched_masks():
    K = np.eye(3)
    with pytest.raises(InvalidArgumentError) as caught:
        crop_view(K, np.eye(4), np.ones((4, 4), np.float32), np.zeros((4, 4), bool))
    assert caught.value.reason == "EMPTY_MASK"
    with pytest.raises(InvalidArgumentError) as caught:
        crop_view(K, np.eye(4), np.ones((4, 5), np.float32), np.ones((4, 4), bool))
    assert caught.value.reason == "SIZE_MISMATCH"


def test_views_from_sequence_picks_frames_with_the_id(tmp_path):
    # Frames 0 and 3 do not label the fruit 3; the nearest frames have the largest masks.
    write_sphere_sequence(tmp_path, [0, 3, 3, 0, 3, 3])
    views = views_from_sequence(tmp_path, 3, max_views=2)
    assert len(views) == 2
    # Frame 1 and 2 are the closest of 1, 2, 4, 5: largest masks, kept in frame order.
    sizes = [int(view.mask.sum()) for view in views]
    assert sizes[0] >= sizes[1] > 0
    for view in views:
        # The sphere's centre projects inside the crop, onto a fruit pixel, at the right depth.
        pixel, z = _project(view.K, view.T_world_camera, SPHERE_CENTRE)
        u, v = np.floor(pixel).astype(int)
        assert view.mask[v, u]
        assert view.depth_m[v, u] == pytest.approx(z - 0.02, abs=2e-3)
    assert len(views_from_sequence(tmp_path, 3, max_views=10)) == 4


def test_views_from_sequence_unknown_id_is_not_found(tmp_path):
    write_sphere_sequence(tmp_path, [3, 3])
    with pytest.raises(NotFoundError) as caught:
        views_from_sequence(tmp_path, 9)
    assert caught.value.reason == "INSTANCE_NOT_FOUND"


def test_groundtruth_ids_follow_per_frame_labels(tmp_path):
    # A segmenter's labels change per frame: fruit 42 is label 3, then 5, then 3.
    write_sphere_sequence(tmp_path, [3, 5, 3])
    groundtruth = tmp_path / "groundtruth"
    groundtruth.mkdir()
    (groundtruth / "fruits.json").write_text("[]")
    (groundtruth / "frame_labels.json").write_text(json.dumps([{"3": 42}, {"5": 42}, {"3": None}]))
    assert len(views_from_sequence(tmp_path, 42, use_groundtruth_ids=True)) == 2
    assert len(views_from_sequence(tmp_path, 3)) == 2  # the contract: pixels == ID
    with pytest.raises(NotFoundError):
        views_from_sequence(tmp_path, 43, use_groundtruth_ids=True)
