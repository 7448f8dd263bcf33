"""Observed fraction, and the restarts of a mostly unseen strawberry from several rotations.

Strawberry 2000 of the third benchmark set is 33 % visible: its first fit ends with the fruit
lying on its side (79 deg off, flagged implausible); refitted from five rotations, the
lowest-cost plausible fit is within a few degrees of the truth.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fruitmap.completer.coverage import observed_fraction
from fruitmap.completer.pipeline import complete
from fruitmap.completer.request_codec import input_from_request, request_from_input
from fruitmap.completer.types import CompletionParams, CompletionStatus
from fruitmap.evaluation import metrics
from fruitmap.evaluation.partial_fruit_cases import make_case
from fruitmap.priors.prior import load_prior


def test_observed_fraction_is_the_share_of_the_surface_near_the_points():
    rng = np.random.default_rng(0)
    sphere = rng.normal(size=(20_000, 3))
    sphere *= 0.03 / np.linalg.norm(sphere, axis=1, keepdims=True)
    cap = sphere[sphere[:, 2] > 0.015]  # z > R / 2: a quarter of the sphere's area
    fraction = observed_fraction(sphere, cap[::10])
    assert 0.25 < fraction < 0.30  # the cap, plus a 4 mm band around its rim
    assert observed_fraction(sphere, sphere) == 1.0
    assert observed_fraction(sphere, sphere + np.array([1.0, 0.0, 0.0])) == 0.0
    assert observed_fraction(np.zeros((0, 3)), sphere) == 0.0


@pytest.fixture(scope="module")
def mostly_unseen():
    case = make_case("strawberry", 0, count=20, first=2000)  # `fruitmap bench --first-case 2000`
    return case, input_from_request(request_from_input(case.inp))


def _with(inp, **overrides):
    return dataclasses.replace(inp, params=dataclasses.replace(CompletionParams(), **overrides))


def test_a_mostly_unseen_strawberry_is_refitted_from_several_rotations(mostly_unseen):
    case, inp = mostly_unseen
    prior = load_prior("strawberry")
    single = complete(_with(inp, restart_below_coverage=0.0), prior)
    restarted = complete(inp, prior)  # the species' default: restart below 0.4

    assert single.observed_fraction < 0.4
    assert "refitted from" not in single.status_message
    assert metrics.rotation_error_deg(single.T_world_object, case.T_world_object) > 45.0
    assert single.status is CompletionStatus.IMPLAUSIBLE

    assert "refitted from 5 rotations" in restarted.status_message
    assert metrics.rotation_error_deg(restarted.T_world_object, case.T_world_object) < 10.0
    assert restarted.status is CompletionStatus.CONVERGED
    assert sum(restarted.term_costs.values()) < sum(single.term_costs.values())


def test_a_given_start_pose_is_never_restarted(mostly_unseen):
    _, inp = mostly_unseen
    prior = load_prior("strawberry")
    eager = _with(inp, restart_below_coverage=0.9)  # any fit of this fruit would be restarted
    assert "refitted from" in complete(eager, prior).status_message
    started = complete(eager, prior, start_T_world_object=_upright_pose(inp, prior))
    assert started.observed_fraction < 0.9
    assert "refitted from" not in started.status_message


def _upright_pose(inp, prior) -> np.ndarray:
    from fruitmap.completer.initialisation import initial_guess

    cameras = np.array([view.T_world_camera[:3, 3] for view in inp.views])
    return initial_guess(inp.points_world, cameras, prior).T_world_object
