"""The hard benchmark set: large leaves, a short stretch of travel, little seen; its baseline
and its table binned by the share seen."""

from __future__ import annotations

import numpy as np
import pytest

from fruitmap.errors import InvalidArgumentError
from fruitmap.evaluation.completer_benchmark import (
    HULL_VARIANT,
    BenchmarkConfig,
    CaseInfo,
    CaseRun,
    hull_run,
    visibility_table,
)
from fruitmap.evaluation.harness import Score
from fruitmap.evaluation.partial_fruit_cases import (
    HARD_SEED_OFFSET,
    HARD_TRAVEL_M,
    SEED_OFFSET,
    make_case,
)
from fruitmap.species import SCENE_SEEDS

pytestmark = pytest.mark.numeric


@pytest.fixture(scope="module")
def hard_cases():
    return [make_case("strawberry", index, 10, case_set="hard") for index in (0, 9)]


def test_hard_cases_are_their_own_fruits_seen_from_a_short_straight_travel(hard_cases):
    for index, case in zip((0, 9), hard_cases, strict=True):
        assert case.seed == SCENE_SEEDS.start + HARD_SEED_OFFSET + index
        assert case.name == f"strawberry-hard-{index:02d}"
        eyes = np.array([view.T_world_camera[:3, 3] for view in case.inp.views])
        if len(eyes) > 1:
            spread = eyes.max(axis=0) - eyes.min(axis=0)
            assert spread[0] <= HARD_TRAVEL_M + 1e-9  # along the row
            assert spread[1] < 1e-9 and spread[2] < 1e-9  # one straight line
    assert SEED_OFFSET != HARD_SEED_OFFSET


def test_hard_cases_see_little_and_their_targets_spread(hard_cases):
    first, last = hard_cases
    assert 0.0 < first.visibility < 0.25  # target 8 %
    assert first.visibility < last.visibility < 0.7  # target 57 %


def test_an_unknown_case_set_is_refused():
    with pytest.raises(ValueError, match="case_set"):
        make_case("strawberry", 0, 1, case_set="easy")
    with pytest.raises(InvalidArgumentError) as error:
        BenchmarkConfig(case_set="easy").check()
    assert error.value.reason == "BAD_ARG"
    assert "--set hard" in BenchmarkConfig(case_set="hard").command()
    assert "--set" not in BenchmarkConfig().command()


def test_the_hull_baseline_scores_the_shape_and_has_no_pose(hard_cases):
    run = hull_run(hard_cases[1])
    assert run.variant == HULL_VARIANT and run.ok
    assert 0.0 < run.score.chamfer_mm < 20.0 and 0.0 <= run.score.fscore <= 1.0
    assert np.isnan(run.score.rotation_error_deg) and np.isnan(run.score.translation_error_mm)


def _run(variant: str, visibility: float, chamfer: float) -> CaseRun:
    info = CaseInfo("strawberry", f"c{visibility}", 0, visibility, "procedural", 100, 5)
    nan = float("nan")
    tran = nan if variant == HULL_VARIANT else 2.0
    score = Score(chamfer, 0.5, 0.5, 0.5, nan, tran, nan, 0, "converged", nan, nan, nan)
    return CaseRun(info, variant, 0.1, score=score)


def test_the_table_bins_by_the_share_seen():
    runs = [
        _run("full", 0.1, 4.0),
        _run("full", 0.15, 2.0),
        _run("full", 0.5, 1.0),
        _run(HULL_VARIANT, 0.1, 6.0),
    ]
    table = visibility_table(runs)
    assert "| strawberry | full | 3.00 / 50.0 / 2.0 (2) | - | 1.00 / 50.0 / 2.0 (1) |" in table
    assert "| strawberry | convex_hull | 6.00 / 50.0 (1) | - | - |" in table


def test_a_case_always_gives_a_request_worth_of_points():
    # Case 0 of the 20-case strawberry hard set: the arrangement nearest its 6 % target shows
    # the fruit with 37 fused points, fewer than a completer accepts; the case draws on.
    from fruitmap.completer.request_codec import MIN_POINTS

    case = make_case("strawberry", 0, 20, case_set="hard")
    assert len(case.inp.points_world) >= MIN_POINTS
    assert case.visibility < 0.2
