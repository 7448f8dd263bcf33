"""What the views rule out: the contradicted fractions of a mesh and of the points, and the
IMPLAUSIBLE status their difference triggers.

A shape the prior cannot bend to (here a 20 cm capsule given to the sweet pepper prior, as the
YCB banana of docs/decisions/016-contradicted-excess.md) spills into space the views saw empty;
a good fit does not, and camera poses that are off raise the points' share as much as the
mesh's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from completer_fixtures import SPHERE_CENTRE, SPHERE_RADIUS_M, sphere_input, with_background

from fruitmap.completer.pipeline import complete
from fruitmap.completer.request_codec import (
    input_from_request,
    request_from_input,
    response_from_result,
    result_from_response,
)
from fruitmap.completer.types import CompletionParams, CompletionStatus
from fruitmap.completer.view_agreement import contradicted_fraction
from fruitmap.evaluation.camera_error import with_camera_error
from fruitmap.evaluation.partial_fruit_cases import make_case
from fruitmap.priors.prior import load_prior

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

REASON = "the shape does not fit what was seen"


def _sphere_mesh(radius_m: float) -> np.ndarray:
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=radius_m)
    return np.asarray(mesh.vertices) + SPHERE_CENTRE


def test_a_mesh_larger_than_the_seen_fruit_is_contradicted_and_the_right_one_is_not():
    views = [with_background(view) for view in sphere_input(n_points=50, views=2).views]
    assert contradicted_fraction(_sphere_mesh(SPHERE_RADIUS_M), views) < 0.02
    # 1.5x the radius: its rim hangs where both cameras saw the wall behind the fruit.
    assert contradicted_fraction(_sphere_mesh(1.5 * SPHERE_RADIUS_M), views) > 0.2
    # A smaller mesh lies inside the seen fruit: nothing contradicts it (the observed fraction
    # is what reports the unexplained points).
    assert contradicted_fraction(_sphere_mesh(0.7 * SPHERE_RADIUS_M), views) < 0.02
    assert contradicted_fraction(_sphere_mesh(1.5 * SPHERE_RADIUS_M), []) == 0.0
    assert contradicted_fraction(np.zeros((0, 3)), views) == 0.0


def _wire(case_input):
    return input_from_request(request_from_input(case_input))


@pytest.fixture(scope="module")
def capsule_case():
    capsule = trimesh.creation.capsule(height=0.16, radius=0.02, count=[16, 16])
    capsule.apply_translation(-0.5 * capsule.bounds.sum(axis=0))  # the object frame's centre
    return make_case("sweet_pepper", 8, 10, shape=capsule, shape_source="capsule")


def test_a_shape_the_prior_cannot_fit_is_reported_implausible(capsule_case):
    prior = load_prior("sweet_pepper")
    result = complete(_wire(capsule_case.inp), prior)
    assert result.contradicted_fraction > 0.4
    assert result.points_contradicted_fraction < 0.1
    assert result.status is CompletionStatus.IMPLAUSIBLE
    assert REASON in result.status_message

    # The threshold is the caller's: at 1 the check never fires (the mesh is the same).
    params = CompletionParams(max_contradicted_excess=1.0)
    relaxed = complete(dataclasses.replace(_wire(capsule_case.inp), params=params), prior)
    assert REASON not in relaxed.status_message
    assert relaxed.contradicted_fraction == pytest.approx(result.contradicted_fraction)

    # The fractions reach a gRPC caller unchanged.
    returned = result_from_response(response_from_result(result, request_id="r"))
    assert returned.contradicted_fraction == result.contradicted_fraction
    assert returned.points_contradicted_fraction == result.points_contradicted_fraction
    assert returned.observed_fraction == result.observed_fraction > 0.0
    assert returned.status is CompletionStatus.IMPLAUSIBLE


def test_camera_pose_errors_raise_both_shares_and_do_not_flag_a_good_fit():
    # Strawberry 5 of a 12-case set: with 5 mm camera errors its mesh's contradicted fraction
    # alone (0.34) would exceed 0.2, but its points' share rises as much (0.31; decision 016).
    case = make_case("strawberry", 5, 12)
    prior = load_prior("strawberry")
    exact = complete(_wire(case.inp), prior)
    drifted = complete(_wire(with_camera_error(case.inp, 0.005, case.seed)), prior)
    assert exact.points_contradicted_fraction < 0.05
    assert drifted.points_contradicted_fraction > 0.15
    assert drifted.contradicted_fraction > exact.contradicted_fraction + 0.1
    assert REASON not in drifted.status_message


def test_a_good_fit_is_not_contradicted():
    case = make_case("sweet_pepper", 10, 20)  # a benchmark pepper, 56 % visible
    result = complete(_wire(case.inp), load_prior("sweet_pepper"))
    assert result.contradicted_fraction < 0.05
    assert result.status is CompletionStatus.CONVERGED
