"""Observed fraction, and the restarts of a mostly unseen fruit from several rotations.

Strawberry 2000 of the third benchmark set is 33 % visible. Whether its single fit ends near
the truth or 50-100 deg off depends on the fit's seed (2-98 deg over seeds 0-9) and hence on a
machine's rounding, so these tests assert what the restarts guarantee whatever the single fit
does: they run whenever the observed fraction is below the threshold, the first fit competes,
and the kept fit is the lowest-cost plausible one. How often restarts fix a wrong fit is a
rate, measured over benchmark sets (docs/decisions/001-portable-tests.md).
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from fruitmap.completer import plausibility
from fruitmap.completer.coverage import observed_fraction
from fruitmap.completer.initialisation import mean_shape_extent
from fruitmap.completer.pipeline import _lowest_cost_plausible, complete
from fruitmap.completer.request_codec import input_from_request, request_from_input
from fruitmap.completer.residual_block import FitState
from fruitmap.completer.types import CompletionParams
from fruitmap.evaluation.partial_fruit_cases import make_case
from fruitmap.geometry import sim3, so3
from fruitmap.priors.prior import load_prior
from fruitmap.species import species_info

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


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


# What status_message says after the restarts (not the refit from upright of step 3).
RESTARTED = "rotations, kept"


@pytest.fixture(scope="module")
def mostly_unseen():
    case = make_case("strawberry", 0, count=20, first=2000)  # `fruitmap bench --first-case 2000`
    return case, input_from_request(request_from_input(case.inp))


def _with(inp, **overrides):
    return dataclasses.replace(inp, params=CompletionParams(**overrides))


def _cost(result) -> float:
    return float(sum(result.term_costs.values()))


def _pose_plausible(result, prior) -> bool:
    bounds = plausibility.bounds_for(
        species_info(result.species).height_range_m, mean_shape_extent(prior).height_m
    )
    return not plausibility.check(result.T_world_object, bounds)


def test_a_mostly_unseen_fruit_is_refitted_whatever_its_first_fit_says(mostly_unseen):
    _, inp = mostly_unseen
    prior = load_prior("strawberry")
    single = complete(_with(inp, restart_below_coverage=0.0, spread_below_coverage=0.0), prior)
    restarted = complete(inp, prior)  # the species' default: restart below 0.4

    # 0.29-0.35 over fit seeds 0-9: far below the threshold on any machine.
    assert single.observed_fraction < 0.4
    assert RESTARTED not in single.status_message
    assert "refitted from 5 rotations" in restarted.status_message
    # The single fit is the restarted run's first candidate (same seed, same computation), and
    # the lowest-cost plausible candidate is kept: never a costlier plausible fit, never an
    # implausible pose while a plausible candidate exists.
    if _pose_plausible(single, prior):
        assert _cost(restarted) <= _cost(single)
        assert _pose_plausible(restarted, prior)
    kept_first = "kept the first fit" in restarted.status_message
    assert kept_first == (_cost(restarted) == _cost(single))
    # Only the restarted run has fits to spread its diameter and pose over (size_spread.py,
    # pose_spread.py).
    assert single.size.diameter_range is None and single.pose_spread is None
    assert restarted.pose_spread is not None and restarted.pose_spread.fits <= 6
    spread = restarted.size.diameter_range
    assert spread is not None and 1 <= spread.fits <= 6
    assert spread.min_m <= restarted.size.equatorial_diameter_m <= spread.max_m


def test_the_lowest_cost_plausible_fit_is_kept():
    bounds = plausibility.PlausibilityBounds(scale_range=(0.5, 1.5), max_tilt_deg=60.0)
    upright = sim3.from_parts(1.0, np.eye(3), [0.0, 0.0, 1.0])
    lying = sim3.from_parts(1.0, so3.exp([np.radians(80.0), 0.0, 0.0]), [0.0, 0.0, 1.0])

    def fit(T_world_object, cost):
        return SimpleNamespace(state=FitState(sim3.inverse(T_world_object), None), cost=cost)

    fits = [fit(upright, 3.0), fit(lying, 1.0), fit(upright, 2.0), fit(upright, 2.5)]
    assert _lowest_cost_plausible(fits, bounds) == 2  # the lying fit is cheaper but implausible
    assert _lowest_cost_plausible([fit(lying, 2.0), fit(lying, 1.0)], bounds) == 1  # none is


def test_a_given_start_pose_is_never_restarted(mostly_unseen):
    _, inp = mostly_unseen
    prior = load_prior("strawberry")
    eager = _with(inp, restart_below_coverage=0.9)  # any fit of this fruit would be restarted
    assert RESTARTED in complete(eager, prior).status_message
    started = complete(eager, prior, start_T_world_object=_upright_pose(inp, prior))
    assert started.observed_fraction < 0.9
    assert RESTARTED not in started.status_message


def _upright_pose(inp, prior) -> np.ndarray:
    from fruitmap.completer.initialisation import initial_guess

    cameras = np.array([view.T_world_camera[:3, 3] for view in inp.views])
    return initial_guess(inp.points_world, cameras, prior).T_world_object
