"""The completer benchmark's fixed cases and its summary table."""

from __future__ import annotations

import numpy as np
import pytest

from fruitmap.cli.bench_completer import markdown_table, summarise
from fruitmap.completer.request_codec import MIN_POINTS, input_from_request, request_from_input
from fruitmap.evaluation.partial_fruit_cases import VIEWS, make_case
from fruitmap.species import SCENE_SEEDS


@pytest.mark.parametrize(("species", "index"), [("sweet_pepper", 0), ("strawberry", 19)])
def test_case_is_a_valid_partial_view_of_its_fruit(species, index):
    case = make_case(species, index, 20)
    assert case.seed in SCENE_SEEDS
    assert 0.2 <= case.visibility <= 0.95
    assert len(case.inp.views) == VIEWS
    assert len(case.inp.points_world) >= MIN_POINTS
    # The points lie on (or within sensor noise of) the true surface, mostly.
    from scipy.spatial import cKDTree

    surface = case.mesh_world.sample(20000)
    distance_m, _ = cKDTree(surface).query(case.inp.points_world)
    assert np.median(distance_m) < 0.003
    # Every view sees the fruit inside its crop, and the case survives the wire format.
    for view in case.inp.views:
        assert view.mask.sum() >= 50 and view.mask.shape == view.depth_m.shape
    decoded = input_from_request(request_from_input(case.inp))
    assert len(decoded.views) == VIEWS


def test_held_out_cases_are_other_shapes_with_their_own_names():
    benchmark, held_out = make_case("strawberry", 3, 20), make_case("strawberry", 3, 20, 1000)
    assert held_out.seed == benchmark.seed + 1000 and held_out.seed in SCENE_SEEDS
    assert held_out.name == "strawberry-1003" and benchmark.name == "strawberry-03"
    assert not np.allclose(held_out.T_world_object, benchmark.T_world_object)


def test_cases_are_fixed():
    first, second = make_case("strawberry", 3, 20), make_case("strawberry", 3, 20)
    np.testing.assert_array_equal(first.inp.points_world, second.inp.points_world)
    np.testing.assert_array_equal(first.T_world_object, second.T_world_object)
    assert first.visibility == second.visibility


def test_summary_medians_and_failures():
    rows = [
        {
            "species": "s",
            "variant": "full",
            "case": "a",
            "time_s": 1.0,
            "chamfer_mm": 2.0,
            "fscore": 0.9,
            "rotation_error_deg": 5.0,
            "translation_error_mm": 3.0,
        },
        {
            "species": "s",
            "variant": "full",
            "case": "b",
            "time_s": 3.0,
            "chamfer_mm": 4.0,
            "fscore": 0.7,
            "rotation_error_deg": 7.0,
            "translation_error_mm": 1.0,
        },
        {"species": "s", "variant": "full", "case": "c", "time_s": 9.0, "error": "X: failed"},
    ]
    entry = summarise(rows)["s"]["full"]
    assert entry["failed"] == 1 and entry["cases"] == 3
    assert entry["median_time_s"] == 2.0 and entry["mean_time_s"] == 2.0  # failures excluded
    assert entry["mean_chamfer_mm"] == 3.0
    assert entry["mean_fscore"] == pytest.approx(0.8)
    table = markdown_table(summarise(rows), {})
    assert "| s | full | 2.000 (2.000) | 3.00 (3.00) | 80.0 (80.0) |" in table
