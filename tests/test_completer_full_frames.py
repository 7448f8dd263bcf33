"""A full frame costs what its crop costs: the completer crops every view to the fruit first.

A 2 cm sphere 1.4 m away fills about 40 x 40 pixels of a 1920 x 1080 frame (f = 1380 px). The
completion of the full frame, of a 640 x 480 frame of the same fruit (same focal length and
optical axis) and of the crop the mapper would send must be the same computation: the same
pose and mesh to the last bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from completer_fixtures import SPECIES, train_tiny_prior

from fruitmap.completer.pipeline import complete
from fruitmap.completer.types import CompletionInput, CompletionParams, ViewObservation
from fruitmap.geometry.camera import look_at, pixel_directions
from fruitmap.view_crops import crop_view, cropped_for_completion

pytestmark = pytest.mark.numeric

RADIUS_M = 0.02
CENTRE = np.array([0.05, 0.0, 1.2])
FOCAL_PX = 1380.0
WALL_BEHIND_M = 0.3
PADDING_PX = CompletionParams().background_padding_px


def _full_hd_view(eye: np.ndarray) -> ViewObservation:
    """Analytic depth and mask of the sphere in front of a wall, 1920 x 1080."""
    width, height = 1920, 1080
    K = np.array([[FOCAL_PX, 0.0, width / 2], [0.0, FOCAL_PX, height / 2], [0.0, 0.0, 1.0]])
    T_world_camera = look_at(eye, CENTRE + np.array([0.03, 0.0, 0.02]))  # fruit off-centre
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    directions = pixel_directions(K, u, v)
    c = T_world_camera[:3, :3].T @ (CENTRE - T_world_camera[:3, 3])
    a = np.sum(directions**2, axis=-1)
    b = -2.0 * directions @ c
    disc = b * b - 4 * a * (c @ c - RADIUS_M**2)
    hit = disc > 0
    wall = np.linalg.norm(CENTRE - eye) + WALL_BEHIND_M
    depth = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), wall)
    return ViewObservation(K, T_world_camera, depth.astype(np.float32), hit)


def _vga_window(view: ViewObservation) -> ViewObservation:
    """The 640 x 480 frame with the same focal length and optical axis."""
    x0, y0 = 960 - 320, 540 - 240
    K = view.K.copy()
    K[0, 2] -= x0
    K[1, 2] -= y0
    return ViewObservation(
        K,
        view.T_world_camera,
        view.depth_m[y0 : y0 + 480, x0 : x0 + 640].copy(),
        view.mask[y0 : y0 + 480, x0 : x0 + 640].copy(),
    )


@pytest.fixture(scope="module")
def frames():
    eyes = [CENTRE + 1.4 * np.array([np.sin(a), -np.cos(a), 0.05]) for a in (-0.15, 0.15)]
    full = [_full_hd_view(eye) for eye in eyes]
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(2000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = CENTRE + RADIUS_M * directions[directions[:, 1] < -0.2][:400]
    return full, points


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    return train_tiny_prior(tmp_path_factory.mktemp("prior") / "tiny.pt")


def test_a_full_frame_is_cropped_to_the_padded_mask_box(frames):
    full, _ = frames
    for view in full:
        crop = cropped_for_completion(view, PADDING_PX)
        assert crop.mask.sum() == view.mask.sum()  # every fruit pixel kept
        assert crop.mask.shape[0] < 120 and crop.mask.shape[1] < 120  # not 1080 x 1920
        rows, cols = np.nonzero(crop.mask)
        assert rows.min() >= PADDING_PX and cols.min() >= PADDING_PX  # the background margin
        assert crop.mask.shape[0] - 1 - rows.max() >= PADDING_PX
        # Same rays: a crop pixel and its full-frame pixel look the same way.
        offset = view.K[:2, 2] - crop.K[:2, 2]
        np.testing.assert_allclose(offset, np.round(offset))
        y, x = rows[0], cols[0]
        assert crop.depth_m[y, x] == view.depth_m[y + int(offset[1]), x + int(offset[0])]


def test_a_crop_is_cropped_to_itself_and_an_empty_mask_is_left_alone(frames):
    view = frames[0][0]
    crop = cropped_for_completion(view, PADDING_PX)
    again = cropped_for_completion(crop, PADDING_PX)
    assert again is crop
    mapper_crop = crop_view(view.K, view.T_world_camera, view.depth_m, view.mask)
    recropped = cropped_for_completion(mapper_crop, PADDING_PX)
    np.testing.assert_array_equal(recropped.depth_m, mapper_crop.depth_m)
    np.testing.assert_array_equal(recropped.K, mapper_crop.K)
    empty = ViewObservation(view.K, view.T_world_camera, view.depth_m, np.zeros_like(view.mask))
    assert cropped_for_completion(empty, PADDING_PX) is empty


def test_full_hd_vga_and_cropped_frames_give_the_same_completion(frames, prior):
    full, points = frames
    params = CompletionParams(max_iterations=5, mesh_resolution_m=0.004)

    def completed(views):
        return complete(CompletionInput(SPECIES, points, views, params), prior)

    results = [
        completed(full),
        completed([_vga_window(view) for view in full]),
        completed([cropped_for_completion(view, PADDING_PX) for view in full]),
    ]
    for other in results[1:]:
        np.testing.assert_array_equal(other.T_world_object, results[0].T_world_object)
        np.testing.assert_array_equal(other.vertices_world, results[0].vertices_world)
        assert other.term_costs == results[0].term_costs


def test_the_completion_works_on_the_crops_from_its_first_step(frames, prior, monkeypatch):
    import fruitmap.completer.pipeline as pipeline

    seen = []
    original = pipeline._initialise

    def spy(inp, *args, **kwargs):
        seen.extend(view.mask.shape for view in inp.views)
        return original(inp, *args, **kwargs)

    monkeypatch.setattr(pipeline, "_initialise", spy)
    full, points = frames
    params = CompletionParams(max_iterations=1, mesh_resolution_m=0.004)
    complete(CompletionInput(SPECIES, points, full, params), prior)
    assert len(seen) == 2 and all(h < 120 and w < 120 for h, w in seen)


def test_the_mesh_check_sees_as_far_as_the_mesh_reaches(frames):
    from fruitmap.completer.view_consistency import contradicted_points
    from fruitmap.view_crops import cropped_around

    full, _ = frames
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(3000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    too_big = CENTRE + 2.5 * RADIUS_M * directions  # a mesh far larger than the fruit
    for view in full:
        around = cropped_around(view, too_big, PADDING_PX)
        assert around.mask.shape[0] < view.mask.shape[0] / 4  # still a crop of the frame
        mask_crop = cropped_for_completion(view, PADDING_PX)
        assert around.mask.size > mask_crop.mask.size  # but wider than the mask's box
        np.testing.assert_array_equal(
            contradicted_points(too_big, [around]), contradicted_points(too_big, [view])
        )
        # Points inside a mapper crop give the crop back as it is.
        mapper_crop = crop_view(view.K, view.T_world_camera, view.depth_m, view.mask)
        assert cropped_around(mapper_crop, CENTRE + 0.5 * RADIUS_M * directions, 20) is mapper_crop
