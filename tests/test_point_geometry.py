"""Points that cannot be a fruit's submap are refused (services/completer/point_geometry.py):
100 collinear points, and points 0.5 m or 50 m away from their views, both of which used to
come back CONVERGED; real partial views of a fruit are not."""

from __future__ import annotations

import numpy as np
import pytest
from completer_fixtures import SPHERE_CENTRE, sphere_input

from fruitmap.completer.point_geometry import MIN_CROSS_SPREAD_M, cross_spread_m
from fruitmap.completer.request_codec import input_from_request, request_from_input
from fruitmap.completer.types import CompletionInput
from fruitmap.errors import InvalidArgumentError


def _with_points(points: np.ndarray) -> CompletionInput:
    inp = sphere_input()
    return CompletionInput(inp.species, points, inp.views, inp.params)


def _reason(inp: CompletionInput) -> str:
    with pytest.raises(InvalidArgumentError) as caught:
        input_from_request(request_from_input(inp))
    return caught.value.reason


def test_the_test_fruit_passes():
    inp = input_from_request(request_from_input(sphere_input()))
    assert cross_spread_m(inp.points_world) > 10 * MIN_CROSS_SPREAD_M


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.3, -0.5, 0.8)])
def test_100_collinear_points_are_degenerate(direction):
    unit = np.asarray(direction) / np.linalg.norm(direction)
    along = np.linspace(-0.02, 0.02, 100)[:, None] * unit
    assert _reason(_with_points(SPHERE_CENTRE + along)) == "DEGENERATE_POINTS"


def test_a_line_with_noise_below_a_voxel_is_degenerate_and_a_strip_two_voxels_wide_is_not():
    rng = np.random.default_rng(0)
    along = rng.uniform(-0.03, 0.03, size=(200, 1)) * np.array([1.0, 0.0, 0.0])
    # Uniform across 1 mm in z (RMS 0.29 mm): a line at a 3 mm submap's resolution.
    thin = SPHERE_CENTRE + along + rng.uniform(-0.0005, 0.0005, size=(200, 1)) * [0, 0, 1.0]
    assert _reason(_with_points(thin)) == "DEGENERATE_POINTS"
    # Uniform across 6 mm (RMS 1.7 mm), on the sphere's front so that the views see it.
    strip = SPHERE_CENTRE + along + rng.uniform(-0.003, 0.003, size=(200, 1)) * [0, 0, 1.0]
    strip[:, 1] -= 0.015
    input_from_request(request_from_input(_with_points(strip)))


@pytest.mark.parametrize("distance_m", [0.5, 50.0])
@pytest.mark.parametrize("axis", ["sideways", "away from the cameras"])
def test_points_far_from_their_views_are_not_in_them(distance_m, axis):
    offset = {"sideways": [0.0, 0.0, 1.0], "away from the cameras": [0.0, 1.0, 0.0]}[axis]
    points = sphere_input().points_world + distance_m * np.asarray(offset)
    assert _reason(_with_points(points)) == "POINTS_NOT_IN_VIEWS"


def test_a_single_view_of_another_place_is_named():
    inp = sphere_input()
    moved = inp.views[1]
    T = moved.T_world_camera.copy()
    T[2, 3] += 0.5  # this camera's pose is half a metre off
    inp.views[1] = type(moved)(moved.K, T, moved.depth_m, moved.mask)
    with pytest.raises(InvalidArgumentError) as caught:
        input_from_request(request_from_input(inp))
    assert caught.value.reason == "POINTS_NOT_IN_VIEWS"
    assert caught.value.metadata["field"] == "views[1]"


# All 20 held-out strawberries: one of them (index 9) has a view that sees 4 of its 226 points.
@pytest.mark.parametrize(("species", "count"), [("sweet_pepper", 6), ("strawberry", 20)])
def test_the_benchmarks_partial_views_pass(species, count):
    from fruitmap.evaluation.partial_fruit_cases import partial_fruit_cases

    for case in partial_fruit_cases(species, count, first=1_000_000):
        input_from_request(request_from_input(case.inp))


def test_a_view_that_only_points_outside_the_tested_subset_reach_is_not_refused():
    from fruitmap.completer.point_geometry import MAX_VIEW_TEST_POINTS, check_views_see_points

    inp = sphere_input()
    seen = inp.points_world[:1]
    # Many points far from every view, and one that the views see, off the subset's stride.
    far = np.repeat(seen + np.array([0.0, 0.0, 50.0]), 3 * MAX_VIEW_TEST_POINTS, axis=0)
    points = np.concatenate([far[:1], seen, far[1:]])
    check_views_see_points(points, inp.views, radius_bound_m=0.04)  # no refusal
    with pytest.raises(InvalidArgumentError):
        check_views_see_points(far, inp.views, radius_bound_m=0.04)
