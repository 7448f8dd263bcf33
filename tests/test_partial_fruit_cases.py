"""The completer benchmark's fixed cases and its summary table."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from fruitmap.completer.request_codec import MIN_POINTS, input_from_request, request_from_input
from fruitmap.evaluation.completer_benchmark import (
    CaseInfo,
    CaseRun,
    markdown_table,
    shape_table,
    summarise,
)
from fruitmap.evaluation.harness import Score
from fruitmap.evaluation.partial_fruit_cases import VIEWS, make_case, partial_fruit_cases
from fruitmap.species import SCENE_SEEDS

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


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


def _run(case: str, time_s: float, chamfer_mm: float | None = None, **score) -> CaseRun:
    info = CaseInfo("s", case, 0, 0.5, score.pop("shape", "procedural"), 100, 5)
    variant = score.pop("variant", "full")
    if chamfer_mm is None:
        return CaseRun(info, variant, time_s, error="X: failed")
    values = dict(fscore=0.9, precision=1.0, recall=1.0, rotation_error_deg=5.0)
    values |= dict(translation_error_mm=3.0, scale=1.0, iterations=5, status="converged")
    values |= dict(observed_fraction=0.5, contradicted_fraction=0.0)
    values |= dict(points_contradicted_fraction=0.0) | score
    return CaseRun(info, variant, time_s, score=Score(chamfer_mm=chamfer_mm, **values))


def test_summary_medians_and_failures():
    runs = [
        _run("a", 1.0, 2.0, fscore=0.9, rotation_error_deg=5.0, translation_error_mm=3.0),
        _run("b", 3.0, 4.0, fscore=0.7, rotation_error_deg=7.0, translation_error_mm=1.0),
        _run("c", 9.0),
    ]
    entry = summarise(runs)["s"]["full"]
    assert entry.failed == 1 and entry.cases == 3
    assert entry.median_time_s == 2.0 and entry.mean_time_s == 2.0  # failures excluded
    assert entry.mean["chamfer_mm"] == 3.0
    assert entry.mean["fscore"] == pytest.approx(0.8)
    table = markdown_table(summarise(runs), {})
    assert "| s | full | 2.000 (2.000) | 3.00 (3.00) | 80.0 (80.0) |" in table
    row = runs[0].to_json()
    assert row["case"] == "a" and row["chamfer_mm"] == 2.0 and "error" not in row
    assert runs[2].to_json()["error"] == "X: failed"


def _ellipsoid(radii_m) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=3)
    mesh.apply_scale(radii_m)
    return mesh


def test_given_shapes_replace_the_procedural_ones_in_turn():
    shapes = [(_ellipsoid([0.03, 0.03, 0.04]), "tall"), (_ellipsoid([0.04, 0.035, 0.03]), "flat")]
    cases = partial_fruit_cases("sweet_pepper", 3, shapes=shapes)
    assert [c.shape_source for c in cases] == ["tall", "flat", "tall"]
    for case, (mesh, _) in zip(cases, shapes + shapes[:1], strict=True):
        R, t = case.T_world_object[:3, :3], case.T_world_object[:3, 3]
        np.testing.assert_allclose(case.mesh_world.vertices, mesh.vertices @ R.T + t, atol=1e-12)
        # The observed points are on the given shape, not on a procedural pepper.
        from scipy.spatial import cKDTree

        distance_m, _ = cKDTree(case.mesh_world.sample(20000)).query(case.inp.points_world)
        assert np.median(distance_m) < 0.003
    # The caller's meshes are left as they were.
    np.testing.assert_allclose(np.ptp(shapes[0][0].vertices, axis=0), [0.06, 0.06, 0.08], atol=1e-6)
    # The same poses as the procedural set of the same size: only the shape differs.
    procedural = partial_fruit_cases("sweet_pepper", 3)
    for given, generated in zip(cases, procedural, strict=True):
        assert given.seed == generated.seed
        np.testing.assert_array_equal(given.T_world_object, generated.T_world_object)


def test_bench_completer_on_given_meshes_writes_a_table_per_shape(tmp_path, capsys):
    from fruitmap.cli.main import main

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    _ellipsoid([0.035, 0.033, 0.04]).export(meshes / "round.ply")
    out = tmp_path / "bench"
    argv = ["bench", "completer", "--species", "sweet_pepper", "--count", "2", "--repeats", "1"]
    argv += ["--variants", "full", "--no-grpc", "--fruit-meshes", str(meshes), "--out", str(out)]
    assert main(argv) == 0
    document = json.loads((out / "completer.json").read_text())
    assert document["fruit_meshes"] == str(meshes) and document["mesh_scale"] == 1.0
    assert "--fruit-meshes" in document["command"] and f"--out {out}" in document["command"]
    assert document["config"]["repeats"] == 1 and document["config"]["grpc"] is False
    assert document["parameters"]["sweet_pepper"]["full"]["latent_weight"] == 3e-5
    assert [row["shape"] for row in document["cases"]] == ["round.ply", "round.ply"]
    # A sphere-like 7 cm fruit is within what the pepper prior can fit from partial views.
    assert all(row["chamfer_mm"] < 5.0 for row in document["cases"])
    table = (out / "completer.md").read_text()
    assert "Per given shape" in table and "| sweet_pepper | round.ply | 2 |" in table


@pytest.mark.parametrize(
    ("extra", "reason"),
    [
        (["--mesh-scale", "0"], "BAD_ARG"),
        (["--mesh-scale", "nan"], "BAD_ARG"),
        ([], "BAD_MESH_DIR"),  # the folder does not exist
    ],
)
def test_bench_completer_rejects_bad_mesh_options(tmp_path, capsys, extra, reason):
    from fruitmap.cli.main import main

    argv = ["bench", "completer", "--count", "1", "--variants", "full", "--no-grpc"]
    argv += ["--fruit-meshes", str(tmp_path / "missing"), "--out", str(tmp_path / "o"), *extra]
    assert main(argv) == 1
    assert f"[{reason}]" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("extra", "reason"),
    [
        (["--mesh-scale", "0.1"], "BAD_ARG"),  # a 7 mm fruit: too small for the cases' cameras
        (["--mesh-scale", "10"], "BAD_ARG"),  # 0.7 m across
        (["--mesh-scale", "0.5", "--no-fruit-meshes"], "BAD_ARG"),  # the scale needs meshes
    ],
)
def test_bench_completer_rejects_a_mesh_scale_that_makes_no_fruit(tmp_path, capsys, extra, reason):
    from fruitmap.cli.main import main

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    _ellipsoid([0.035, 0.033, 0.04]).export(meshes / "round.ply")
    argv = ["bench", "completer", "--count", "1", "--variants", "full", "--no-grpc"]
    argv += ["--out", str(tmp_path / "o")]
    if "--no-fruit-meshes" in extra:
        extra = [e for e in extra if e != "--no-fruit-meshes"]
    else:
        argv += ["--fruit-meshes", str(meshes)]
    assert main([*argv, *extra]) == 1
    assert f"[{reason}]" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_per_shape_table_follows_the_variant_asked_for():
    run = _run("a", 1.0, 2.0, shape="a.ply", variant="no_mask", rotation_error_deg=3.0)
    table = shape_table([run, _run("a", 1.0, 9.0, shape="a.ply")], "no_mask")
    assert "| s | a.ply | 1 | 2.00 | 90.0 | 3.0 | 3.0 | 1.00 | 1 converged |" in table
    assert "statuses (no_mask)" in table
