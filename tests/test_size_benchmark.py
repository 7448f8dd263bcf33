"""The size benchmark: its naive estimates on exact shapes, its cases and its table."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fruitmap.completer.types import ViewObservation
from fruitmap.evaluation.partial_fruit_cases import make_case
from fruitmap.evaluation.size_benchmark import (
    SizeCase,
    markdown,
    mask_diameter_m,
    size_cases,
    sphere_diameter_m,
    summary,
)


def _sphere_points(rng, radius, count, centre):
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    directions = directions[directions[:, 1] < 0]  # one side, as one camera sees it
    return centre + radius * directions


def test_the_sphere_estimate_is_exact_on_a_half_sphere_and_ignores_far_points():
    rng = np.random.default_rng(0)
    centre = np.array([0.1, 0.5, 1.2])
    points = _sphere_points(rng, 0.03, 2000, centre)
    assert sphere_diameter_m(points, 0.05) == pytest.approx(0.06, abs=1e-9)
    # Leaf and background depth a dilated mask picks up: far away, and a few near.
    far = centre + rng.uniform(0.2, 0.4, (30, 3))
    near = centre + np.array([0.0, -0.045, 0.0]) + rng.normal(0, 0.002, (20, 3))
    noisy = np.vstack([points, far, near])
    assert sphere_diameter_m(noisy, 0.05) == pytest.approx(0.06, abs=1e-3)
    assert np.isnan(sphere_diameter_m(points[:3], 0.05))


def test_the_mask_estimate_is_width_times_depth_over_f():
    mask = np.zeros((100, 120), bool)
    mask[30:60, 20:70] = True  # 50 px wide
    depth = np.where(mask, 0.8, 0.0).astype(np.float32)
    K = np.array([[400.0, 0, 60], [0, 400.0, 50], [0, 0, 1]])
    view = ViewObservation(K=K, T_world_camera=np.eye(4), depth_m=depth, mask=mask)
    assert mask_diameter_m([view]) == pytest.approx(50 * 0.8 / 400.0)
    wider = ViewObservation(K=K, T_world_camera=np.eye(4), depth_m=depth * 2, mask=mask)
    assert mask_diameter_m([view, wider, wider]) == pytest.approx(50 * 1.6 / 400.0)
    empty = ViewObservation(K=K, T_world_camera=np.eye(4), depth_m=depth, mask=~np.ones_like(mask))
    assert np.isnan(mask_diameter_m([empty]))


@pytest.mark.numeric
@pytest.mark.parametrize("views", [1, 5])
def test_single_and_five_view_cases_spread_the_unoccluded_share(views):
    cases = [make_case("strawberry", i, 3, views=views, target="unoccluded") for i in (0, 2)]
    for case in cases:
        assert 1 <= len(case.inp.views) <= views
        assert 0.0 < case.unoccluded <= 1.0 and 0.0 < case.visibility <= 1.0
    # The targets are 40 % and 80 %: the leaves hide more of the first.
    assert cases[0].unoccluded < cases[1].unoccluded


def test_an_unknown_target_measure_is_refused():
    with pytest.raises(ValueError, match="target"):
        make_case("strawberry", 0, 1, target="area")


@pytest.mark.numeric
def test_a_case_is_completed_and_scored_with_every_estimate():
    from fruitmap.priors.prior import load_prior

    (row,) = size_cases(load_prior("strawberry"), 1, views=1)
    assert row.views == 1 and row.views_used == 1 and row.species == "strawberry"
    for estimate in ("completion", "sphere", "mask"):
        assert np.isfinite(getattr(row, f"{estimate}_mm"))
    assert 20.0 < row.true_diameter_mm < 60.0  # a strawberry's
    assert row.status in ("converged", "max_iterations", "implausible")


def _row(species, views, unoccluded, completion, status="converged"):
    return SizeCase(
        name="x",
        species=species,
        shape_source="procedural",
        views=views,
        views_used=views,
        visibility=0.5,
        unoccluded=unoccluded,
        true_diameter_mm=50.0,
        completion_mm=completion,
        sphere_mm=56.0,
        mask_mm=40.0,
        status=status,
        completion_s=1.0,
    )


def test_summary_bins_by_unoccluded_share_and_counts_failures():
    rows = [
        dataclasses.replace(_row("apple", 1, 0.35, 51.0), range_min_mm=49.0, range_max_mm=52.0),
        _row("apple", 1, 0.6, 47.0),
        _row("apple", 1, 0.8, float("nan"), status="failed: EMPTY_SHAPE"),
        _row("apple", 5, 0.8, 50.5),
    ]
    one, five = summary(rows)
    assert (one["views"], one["cases"], one["failed"]) == (1, 3, 1)
    assert one["completion_mae_mm"] == pytest.approx(2.0)  # the failure has no estimate
    assert one["sphere_mae_mm"] == pytest.approx(6.0) and one["mask_mae_mm"] == pytest.approx(10.0)
    # Every estimate over the same cases: a failed completion's naive estimates do not count.
    failed_with_naive = dataclasses.replace(rows[2], sphere_mm=99.0, mask_mm=1.0)
    (again, _) = summary([rows[0], rows[1], failed_with_naive, rows[3]])
    assert again["sphere_mae_mm"] == pytest.approx(6.0) and again["failed"] == 1
    assert [b["cases"] for b in one["bins"]] == [1, 1, 1]
    assert five["completion_mae_mm"] == pytest.approx(0.5)
    assert one["bias_mm"] == pytest.approx(-1.0)
    assert (one["with_range"], one["truth_in_range"]) == (1, 1)
    table = markdown(rows)
    assert "| apple | 1 | 3 (1) | **2.00** | 6.00 | 10.00 | -1.00 | 1 / 1 |" in table


@pytest.mark.parametrize(
    "extra",
    [["--views", "0"], ["--count", "0"], ["--species", "strawberry", "--prior", "sweet_pepper"]],
)
def test_bench_size_refuses_bad_options(extra, tmp_path, capsys):
    from fruitmap.cli.main import main

    assert main(["bench", "size", "--out", str(tmp_path), *extra]) != 0
    assert "BAD_ARG" in capsys.readouterr().err
