"""Tracking: detections of a frame, rendered submap silhouettes, projective IoU association."""

from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest

from fruitmap.errors import InvalidArgumentError
from fruitmap.geometry.camera import look_at, pixel_directions
from fruitmap.geometry.sphere_points import facing_hemisphere
from fruitmap.mapper.tracking.detections import Detection, detections_in_frame
from fruitmap.mapper.tracking.projective_iou import (
    ProjectiveIouTracker,
    TrackTarget,
    render_target,
)

WIDTH, HEIGHT = 640, 480
K = np.array([[615.0, 0.0, 320.5], [0.0, 615.0, 239.5], [0.0, 0.0, 1.0]])
VOXEL_M = 0.003
RADIUS = 0.04
CENTRE = np.array([0.1, 0.6, 0.8])
# The camera 0.5 m from the sphere's centre, a little above it, looking at it.
EYE = CENTRE + np.array([0.0, -0.49, 0.1])
T_WORLD_CAMERA = look_at(EYE, CENTRE)
T_CAMERA_WORLD = np.linalg.inv(T_WORLD_CAMERA)
# Two touching spheres side by side, seen from the same camera.
RIGHT = T_WORLD_CAMERA[:3, 0]  # the camera's x axis in the world
LEFT_CENTRE, RIGHT_CENTRE = CENTRE - RADIUS * RIGHT, CENTRE + RADIUS * RIGHT


def _hemisphere(centre: np.ndarray, toward: np.ndarray, spacing: float = VOXEL_M) -> np.ndarray:
    return facing_hemisphere(centre, RADIUS, toward, spacing)


@functools.cache
def _sphere_depth(centre: tuple[float, float, float]) -> np.ndarray:
    """Exact z-depth of a sphere seen from T_WORLD_CAMERA (0 where a ray misses it)."""
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    d = pixel_directions(K, u, v) @ T_WORLD_CAMERA[:3, :3].T
    oc = T_WORLD_CAMERA[:3, 3] - np.asarray(centre)
    a = np.einsum("hwi,hwi->hw", d, d)
    b = 2.0 * np.einsum("hwi,i->hw", d, oc)
    disc = b * b - 4 * a * (oc @ oc - RADIUS**2)
    # t multiplies a direction whose camera z is 1, so t is the z-depth.
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    depth = np.where((disc >= 0) & (t > 0), t, 0.0).astype(np.float32)
    depth.flags.writeable = False
    return depth


def _depth(centre: np.ndarray) -> np.ndarray:
    return _sphere_depth(tuple(float(c) for c in centre))


def _target(submap_id: int = 7, centre=CENTRE, species: str = "sweet_pepper") -> TrackTarget:
    return TrackTarget(submap_id, species, _hemisphere(centre, EYE), VOXEL_M)


def _detection(label: int, mask: np.ndarray, species: str = "sweet_pepper") -> Detection:
    v, u = np.nonzero(mask)
    box = (int(u.min()), int(v.min()), int(u.max()) + 1, int(v.max()) + 1)
    return Detection(label, species, mask, box, int(mask.sum()))


def _full_frame(view) -> tuple[np.ndarray, np.ndarray]:
    """A RenderedTarget's mask and depth pasted into full frames."""
    mask = np.zeros((HEIGHT, WIDTH), bool)
    depth = np.full((HEIGHT, WIDTH), np.inf, np.float32)
    x0, y0, x1, y1 = view.box
    mask[y0:y1, x0:x1], depth[y0:y1, x0:x1] = view.mask, view.depth_m
    return mask, depth


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


# -- detections_in_frame ---------------------------------------------------------------------


def test_detections_have_labels_boxes_pixel_counts_and_species():
    instances = np.zeros((40, 60), np.uint16)
    instances[5:10, 20:30] = 3
    instances[30:32, 2:4] = 3  # a label in two pieces: one detection, one box around both
    instances[12:20, 40:60] = 7  # touches the right edge
    instances[0:2, 0:2] = 9  # no species: skipped
    detections = detections_in_frame(instances, {3: "sweet_pepper", 7: "strawberry"})

    assert [d.label for d in detections] == [3, 7]
    three, seven = detections
    assert three.species == "sweet_pepper" and seven.species == "strawberry"
    assert three.box == (2, 5, 30, 32) and seven.box == (40, 12, 60, 20)
    assert three.pixels == 50 + 4 and seven.pixels == 160
    for detection in detections:
        assert detection.mask.shape == instances.shape and detection.mask.dtype == bool
        np.testing.assert_array_equal(detection.mask, instances == detection.label)


def test_no_labels_no_detections_and_bad_images_raise():
    assert detections_in_frame(np.zeros((4, 5), np.uint16), {1: "sweet_pepper"}) == []
    with pytest.raises(InvalidArgumentError) as error:
        detections_in_frame(np.zeros((4, 5, 2), np.uint16), {})
    assert error.value.reason == "BAD_INSTANCES"


# -- render_target ---------------------------------------------------------------------------


def test_rendered_sphere_matches_its_analytic_silhouette_and_depth():
    view = render_target(_target(), K, T_CAMERA_WORLD, (HEIGHT, WIDTH))
    assert view is not None and view.submap_id == 7
    x0, y0, x1, y1 = view.box
    assert view.mask.shape == view.depth_m.shape == (y1 - y0, x1 - x0)
    assert view.depth_m.dtype == np.float32
    assert np.isinf(view.depth_m[~view.mask]).all() and np.isfinite(view.depth_m[view.mask]).all()
    # Only the box is rasterised: a 4 cm sphere at 0.5 m spans about 100 px.
    assert (x1 - x0) < 120 and (y1 - y0) < 120

    mask, depth = _full_frame(view)
    exact = _depth(CENTRE)
    silhouette = exact > 0
    assert _iou(mask, silhouette) > 0.9
    # Away from the rim (where the hemisphere's edge meets tangent rays) depth is within 2 mm.
    interior = cv2.erode(silhouette.view(np.uint8), np.ones((7, 7), np.uint8)).view(bool) & mask
    error = np.abs(depth[interior] - exact[interior])
    assert np.median(error) < 0.001 and np.percentile(error, 95) < 0.002


def test_nothing_is_rendered_behind_the_camera_or_outside_the_image():
    behind = T_WORLD_CAMERA[:3, 3] - 0.5 * T_WORLD_CAMERA[:3, 2]
    assert render_target(_target(centre=behind), K, T_CAMERA_WORLD, (HEIGHT, WIDTH)) is None
    aside = CENTRE + 1.0 * RIGHT  # 1 m to the side at 0.5 m: far outside a 55 deg view
    assert render_target(_target(centre=aside), K, T_CAMERA_WORLD, (HEIGHT, WIDTH)) is None
    empty = TrackTarget(1, "sweet_pepper", np.zeros((0, 3)), VOXEL_M)
    assert render_target(empty, K, T_CAMERA_WORLD, (HEIGHT, WIDTH)) is None


def test_a_sphere_across_the_image_edge_is_clipped_to_the_image():
    # The principal point moved: the sphere's centre projects onto the image's left edge.
    K_edge = K.copy()
    K_edge[0, 2] = 0.0
    view = render_target(_target(), K_edge, T_CAMERA_WORLD, (HEIGHT, WIDTH))
    x0, y0, x1, y1 = view.box
    assert x0 == 0 and 0 < y0 < y1 <= HEIGHT and x1 < WIDTH
    assert view.mask.shape == (y1 - y0, x1 - x0)
    full = render_target(_target(), K, T_CAMERA_WORLD, (HEIGHT, WIDTH))
    # About half the silhouette is left.
    assert 0.4 < view.mask.sum() / full.mask.sum() < 0.6


# -- associate -------------------------------------------------------------------------------


def _associate(detections, targets, depth, tracker=None):
    tracker = tracker or ProjectiveIouTracker()
    return tracker.associate(detections, targets, depth, K, T_WORLD_CAMERA)


def test_a_detection_of_the_rendered_silhouette_matches():
    depth = _depth(CENTRE)
    matches = _associate([_detection(4, depth > 0)], [_target(7)], depth)
    assert [(m.label, m.submap_id) for m in matches] == [(4, 7)]
    assert matches[0].iou > 0.9 and matches[0].depth_error_m < 0.001


def test_the_depth_gate_rejects_a_detection_5_cm_behind_the_submap():
    depth = _depth(CENTRE)
    deeper = np.where(depth > 0, depth + 0.05, 0.0).astype(np.float32)
    assert _associate([_detection(4, depth > 0)], [_target(7)], deeper) == []


def test_species_must_agree():
    depth = _depth(CENTRE)
    detection = _detection(4, depth > 0, species="strawberry")
    assert _associate([detection], [_target(7)], depth) == []


def test_two_touching_spheres_match_each_their_own_submap():
    left, right = _depth(LEFT_CENTRE), _depth(RIGHT_CENTRE)
    left_hit, right_hit = left > 0, right > 0
    # The nearer surface wins where the silhouettes meet (as the segmenter does).
    left_nearer = left_hit & (~right_hit | (left <= right))
    depth = np.where(left_nearer, left, right).astype(np.float32)
    detections = [_detection(1, right_hit & ~left_nearer), _detection(2, left_nearer)]
    targets = [_target(10, LEFT_CENTRE), _target(20, RIGHT_CENTRE)]
    matches = _associate(detections, targets, depth)
    assert [(m.label, m.submap_id) for m in matches] == [(1, 20), (2, 10)]
    assert all(m.iou > 0.8 for m in matches)


def test_greedy_one_to_one_the_better_iou_wins():
    depth = _depth(CENTRE)
    silhouette = depth > 0
    columns = np.nonzero(silhouette.any(axis=0))[0]
    third = silhouette.copy()
    third[:, columns[0] + len(columns) // 3 :] = False
    detections = [_detection(1, third), _detection(2, silhouette)]
    matches = _associate(detections, [_target(7)], depth)
    assert [(m.label, m.submap_id) for m in matches] == [(2, 7)]
    # And one detection over two submaps goes to the one it overlaps best.
    shifted = _target(8, CENTRE + 0.02 * RIGHT)
    assert [m.submap_id for m in _associate([_detection(1, silhouette)], [shifted], depth)] == [8]
    matches = _associate([_detection(1, silhouette)], [shifted, _target(7)], depth)
    assert [(m.label, m.submap_id) for m in matches] == [(1, 7)]


def test_a_detection_half_hidden_by_a_leaf_still_matches():
    depth = _depth(CENTRE).copy()
    silhouette = depth > 0
    columns = np.nonzero(silhouette.any(axis=0))[0]
    leaf = np.zeros_like(silhouette)
    leaf[:, : (columns[0] + columns[-1]) // 2] = True
    depth[leaf & silhouette] -= 0.04  # the leaf, in front of the left half
    visible = silhouette & ~leaf
    matches = _associate([_detection(4, visible)], [_target(7)], depth)
    assert [(m.label, m.submap_id) for m in matches] == [(4, 7)]
    assert matches[0].depth_error_m < 0.001


def test_a_small_visible_part_matches_by_containment_unless_disabled():
    depth = _depth(CENTRE)
    silhouette = depth > 0
    rows = np.nonzero(silhouette.any(axis=1))[0]
    sliver = silhouette.copy()
    sliver[rows[0] + len(rows) // 10 :] = False  # the top tenth: IoU well under 0.15
    detection = _detection(4, sliver)
    matches = _associate([detection], [_target(7)], depth)
    assert [(m.label, m.submap_id) for m in matches] == [(4, 7)] and matches[0].iou < 0.15
    iou_only = ProjectiveIouTracker(min_containment=None)
    assert _associate([detection], [_target(7)], depth, iou_only) == []
    # The depth gate still applies.
    deeper = np.where(depth > 0, depth + 0.05, 0.0).astype(np.float32)
    assert _associate([detection], [_target(7)], deeper) == []
    # A mask mostly outside the silhouette (here: twice the sliver's area above it) does not.
    spilled = sliver.copy()
    columns = np.nonzero(sliver.any(axis=0))[0]
    spilled[rows[0] - 3 * (len(rows) // 10) : rows[0], columns[0] : columns[-1] + 1] = True
    assert sliver.sum() < 0.5 * spilled.sum()
    assert _associate([_detection(4, spilled)], [_target(7)], depth) == []


def test_matches_are_ordered_by_label_and_unseen_targets_are_ignored():
    left, right = _depth(LEFT_CENTRE), _depth(RIGHT_CENTRE)
    depth = np.where((left > 0) & ((right == 0) | (left <= right)), left, right).astype(np.float32)
    detections = [
        _detection(9, (left > 0) & (depth == left)),
        _detection(3, (right > 0) & (depth == right)),
    ]
    behind = T_WORLD_CAMERA[:3, 3] - 0.5 * T_WORLD_CAMERA[:3, 2]
    targets = [_target(1, behind), _target(10, LEFT_CENTRE), _target(20, RIGHT_CENTRE)]
    matches = _associate(detections, targets, depth)
    assert [(m.label, m.submap_id) for m in matches] == [(3, 20), (9, 10)]


PROXIMITY = ProjectiveIouTracker(max_fruit_height_m={"sweet_pepper": 0.12})


def test_a_part_the_submap_never_saw_joins_it_by_proximity():
    # The submap saw only the sphere's left half; now only its right third is visible (the
    # rest hidden, as behind another fruit): no overlap in the image, but the new part lies
    # right beside the old surface.
    depth = _depth(CENTRE).copy()
    silhouette = depth > 0
    columns = np.nonzero(silhouette.any(axis=0))[0]
    right_third = silhouette.copy()
    right_third[:, : columns[-1] - len(columns) // 3] = False
    depth[silhouette & ~right_third] -= 0.05  # something in front of the rest
    points = _hemisphere(CENTRE, EYE)
    left_half = TrackTarget(7, "sweet_pepper", points[(points - CENTRE) @ RIGHT < 0], VOXEL_M)
    detection = _detection(4, right_third)
    assert _associate([detection], [left_half], depth) == []  # the projective test alone
    matches = _associate([detection], [left_half], depth, PROXIMITY)
    assert [(m.label, m.submap_id) for m in matches] == [(4, 7)]
    assert matches[0].iou == 0.0 and matches[0].depth_error_m < 0.048  # the median distance


def test_proximity_does_not_join_a_touching_neighbour():
    left, right = _depth(LEFT_CENTRE), _depth(RIGHT_CENTRE)
    right_nearer = (right > 0) & ((left == 0) | (right < left))
    depth = np.where(right_nearer, right, left).astype(np.float32)
    # Only the left sphere has a submap; the right one is new: together too big for a fruit.
    detection = _detection(5, right_nearer)
    assert _associate([detection], [_target(10, LEFT_CENTRE)], depth, PROXIMITY) == []


# -- bad input -------------------------------------------------------------------------------


def test_bad_input_raises_typed_errors():
    depth = _depth(CENTRE)
    detection = _detection(4, depth > 0)
    target = _target(7)
    tracker = ProjectiveIouTracker()

    def reason(call) -> str:
        with pytest.raises(InvalidArgumentError) as error:
            call()
        return error.value.reason

    small = np.zeros((HEIGHT // 2, WIDTH), np.float32)
    assert reason(lambda: tracker.associate([detection], [target], small, K, T_WORLD_CAMERA)) == (
        "SIZE_MISMATCH"
    )
    assert reason(lambda: tracker.associate([], [], depth[None], K, T_WORLD_CAMERA)) == (
        "SIZE_MISMATCH"
    )
    assert reason(
        lambda: tracker.associate([detection], [target], depth, K[:2], T_WORLD_CAMERA)
    ) == ("BAD_INTRINSICS")
    bad_pose = T_WORLD_CAMERA.copy()
    bad_pose[0, 3] = np.nan
    assert (
        reason(lambda: tracker.associate([detection], [target], depth, K, bad_pose)) == "BAD_POSE"
    )
    assert (
        reason(lambda: tracker.associate([detection], [target], depth, K, np.eye(3))) == "BAD_POSE"
    )
    flat = TrackTarget(7, "sweet_pepper", np.zeros((5, 2)), VOXEL_M)
    assert reason(lambda: tracker.associate([detection], [flat], depth, K, T_WORLD_CAMERA)) == (
        "SIZE_MISMATCH"
    )
    assert reason(lambda: render_target(target, np.eye(4), T_CAMERA_WORLD, (HEIGHT, WIDTH))) == (
        "BAD_INTRINSICS"
    )
    assert reason(lambda: render_target(target, K, np.full((4, 4), np.inf), (HEIGHT, WIDTH))) == (
        "BAD_POSE"
    )
    assert reason(lambda: ProjectiveIouTracker(min_iou=1.5)) == "BAD_TRACKER_SETTING"
