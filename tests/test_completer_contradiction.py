"""The contradicted fraction of a completed mesh, and the IMPLAUSIBLE status it triggers.

A shape the prior cannot bend to (here a 20 cm capsule given to the sweet pepper prior, as the
YCB banana in docs/benchmarks.md) spills into space the views saw empty; a good fit does not.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from completer_fixtures import SPHERE_CENTRE, SPHERE_RADIUS_M, sphere_input
from test_view_consistency import _with_background

from fruitmap.completer.coverage import contradicted_fraction
from fruitmap.completer.pipeline import complete
from fruitmap.completer.request_codec import (
    input_from_request,
    request_from_input,
    response_from_result,
    result_from_response,
)
from fruitmap.completer.types import CompletionParams, CompletionStatus
from fruitmap.evaluation.partial_fruit_cases import make_case
from fruitmap.priors.prior import load_prior

FREE_SPACE_REASON = "where the views saw free space"


def _sphere_mesh(radius_m: float) -> np.ndarray:
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=radius_m)
    return np.asarray(mesh.vertices) + SPHERE_CENTRE


def test_a_mesh_larger_than_the_seen_fruit_is_contradicted_and_the_right_one_is_not():
    views = [_with_background(view) for view in sphere_input(n_points=50, views=2).views]
    assert contradicted_fraction(_sphere_mesh(SPHERE_RADIUS_M), views) < 0.02
    # 1.5x the radius: its rim hangs where both cameras saw the wall behind the fruit.
    assert contradicted_fraction(_sphere_mesh(1.5 * SPHERE_RADIUS_M), views) > 0.2
    # A smaller mesh lies inside the seen fruit: nothing contradicts it (the observed fraction
    # is what reports the unexplained points).
    assert contradicted_fraction(_sphere_mesh(0.7 * SPHERE_RADIUS_M), views) < 0.02
    assert contradicted_fraction(_sphere_mesh(1.5 * SPHERE_RADIUS_M), []) == 0.0
    assert contradicted_fraction(np.zeros((0, 3)), views) == 0.0


@pytest.fixture(scope="module")
def capsule_case():
    capsule = trimesh.creation.capsule(height=0.16, radius=0.02, count=[16, 16])
    capsule.apply_translation(-0.5 * capsule.bounds.sum(axis=0))  # the object frame's centre
    case = make_case("sweet_pepper", 8, 10, shape=capsule, shape_source="capsule")
    return dataclasses.replace(case, inp=input_from_request(request_from_input(case.inp)))


def test_a_shape_the_prior_cannot_fit_is_reported_implausible(capsule_case):
    prior = load_prior("sweet_pepper")
    result = complete(capsule_case.inp, prior)
    assert result.contradicted_fraction > 0.4
    assert result.status is CompletionStatus.IMPLAUSIBLE
    assert FREE_SPACE_REASON in result.status_message

    # The threshold is the caller's: at 1 the check never fires (the mesh is the same).
    params = dataclasses.replace(CompletionParams(), max_contradicted_fraction=1.0)
    relaxed = complete(dataclasses.replace(capsule_case.inp, params=params), prior)
    assert FREE_SPACE_REASON not in relaxed.status_message
    assert relaxed.contradicted_fraction == pytest.approx(result.contradicted_fraction)

    # Both fractions reach a gRPC caller unchanged.
    returned = result_from_response(response_from_result(result, request_id="r"))
    assert returned.contradicted_fraction == result.contradicted_fraction
    assert returned.observed_fraction == result.observed_fraction > 0.0
    assert returned.status is CompletionStatus.IMPLAUSIBLE


def test_a_good_fit_is_not_contradicted():
    case = make_case("sweet_pepper", 10, 20)  # a benchmark pepper, 56 % visible
    inp = input_from_request(request_from_input(case.inp))
    result = complete(inp, load_prior("sweet_pepper"))
    assert result.contradicted_fraction < 0.05
    assert result.status is CompletionStatus.CONVERGED
