"""The uncertainty a completion reports (pose spread, diameter range) is there whenever it is
measured, and is larger when the views that pinned the fruit down are taken away.

One fruit's spread can go either way (the equally good fits of one view may happen to agree),
so the growth is asserted over three benchmark peppers together, where it is several times
over (the diameter ranges measured here: 1.4 mm in all with five views, 10.7 mm with one).
"""

from __future__ import annotations

import dataclasses

import pytest

from fruitmap.completer.pipeline import complete
from fruitmap.evaluation.harness import as_sent
from fruitmap.evaluation.partial_fruit_cases import make_case
from fruitmap.geometry.voxel_average import fused_points
from fruitmap.priors.prior import load_prior

# Outcomes rest on floating-point fits: run again on another numeric path.
pytestmark = pytest.mark.numeric

CASES = (10, 14, 17)  # of the 20-case benchmark set: 60-83 % of the surface seen by five views


def _measured(inp):
    """`inp` with the spread measured at any coverage (default: below half)."""
    return dataclasses.replace(inp, params=inp.params.updated(spread_below_coverage=1.0))


def _one_view(inp):
    """The same fruit seen only by the view that shows the most of it."""
    best = max(inp.views, key=lambda view: len(fused_points([view])))
    return as_sent(dataclasses.replace(inp, views=[best], points_world=fused_points([best])))


@pytest.fixture(scope="module")
def results():
    prior = load_prior("sweet_pepper")
    out = []
    for index in CASES:
        inp = as_sent(make_case("sweet_pepper", index, 20).inp)
        out.append((complete(_measured(inp), prior), complete(_measured(_one_view(inp)), prior)))
    return out


def _range_mm(result) -> float:
    spread = result.size.diameter_range
    return 1000.0 * (spread.max_m - spread.min_m)


def test_the_uncertainty_fields_are_present_when_measured(results):
    for five, one in results:
        for result in (five, one):
            assert result.pose_spread is not None and result.pose_spread.fits >= 2
            assert result.size.diameter_range is not None
            d = result.size.equatorial_diameter_m
            assert result.size.diameter_range.min_m <= d <= result.size.diameter_range.max_m
        assert one.observed_fraction < five.observed_fraction


def test_the_diameter_range_grows_when_views_are_removed(results):
    five = sum(_range_mm(five) for five, _ in results)
    one = sum(_range_mm(one) for _, one in results)
    assert one > 2.0 * five, (one, five)
