"""The main job end to end (`fruitmap demo`), and the scoring of a result folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from fruitmap.cli.main import main
from fruitmap.evaluation.report import score_results, write_report
from fruitmap.run_results import FruitRecord, read_run_results, write_run_results
from fruitmap.sequence import GroundTruth, GroundTruthFruit

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def test_demo_maps_completes_and_scores(tmp_path, capsys):
    out = tmp_path / "demo"
    assert (
        main(
            [
                "demo",
                "--out",
                str(out),
                "--fruits",
                "3",
                "--frames",
                "20",
                "--seed",
                "3",
                "--threads",
                "1",
            ]
        )
        == 0
    )
    run = out / "eval" / "run"
    fruits = json.loads((run / "fruits.json").read_text())
    assert {"id", "species", "T_world_object", "scale", "mesh", "status", "observations"} <= set(
        fruits[0]
    )
    completed = [f for f in fruits if f["mesh"]]
    assert completed, "no fruit was completed"
    for fruit in completed:
        mesh = trimesh.load(run / fruit["mesh"], force="mesh")
        assert mesh.is_watertight
        assert (run / "observations" / f"{fruit['id']}.ply").is_file()
    assert len(trimesh.load(run / "background.ply", force="mesh").faces) > 1000
    report = json.loads((out / "eval" / "report.json").read_text())
    for name in ("run", "perfect_tracking", "oracle"):
        summary = report[name]["completion"]["summary"]
        assert summary["matched_fruits"] >= 1
        # A demo that completes fruits somewhere else entirely would match nothing within 5 cm.
        assert summary["median_translation_error_mm"] < 20.0
    assert report["run"]["tracking"]["merges"] == report["run"]["tracking"]["false_fruits"] == 0
    assert (out / "eval" / "report.md").is_file() and (out / "eval" / "errors.png").is_file()
    assert "report:" in capsys.readouterr().out


def test_demo_hangs_the_given_meshes_and_completes_them(tmp_path, capsys):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    ellipsoid = trimesh.creation.icosphere(subdivisions=3)
    ellipsoid.apply_scale([0.036, 0.034, 0.042])
    ellipsoid.export(meshes / "ellipsoid.ply")
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--fruits", "2", "--frames", "20", "--seed", "3"]
    assert main([*argv, "--threads", "1", "--fruit-meshes", str(meshes)]) == 0
    truth = json.loads((out / "sequence" / "groundtruth" / "fruits.json").read_text())
    assert [Path(f["source"]).name for f in truth] == ["ellipsoid.ply", "ellipsoid.ply"]
    summary = json.loads((out / "eval" / "report.json").read_text())["run"]["completion"]["summary"]
    # Completed and matched (within 5 cm) against the given shapes, not procedural peppers.
    assert summary["matched_fruits"] >= 1
    assert summary["median_chamfer_mm"] < 10.0
    assert "shapes from" in capsys.readouterr().out


def test_demo_refuses_a_mesh_folder_that_is_not_one(tmp_path, capsys):
    argv = ["demo", "--out", str(tmp_path / "demo"), "--fruit-meshes", str(tmp_path / "none")]
    assert main(argv) == 1
    assert "[BAD_MESH_DIR]" in capsys.readouterr().err


def _truth(fruit_id: int, centre, mesh_path) -> GroundTruthFruit:
    T = np.eye(4)
    T[:3, 3] = centre
    return GroundTruthFruit(fruit_id, "sweet_pepper", T, 1.0, mesh_path, np.asarray(centre))


def test_report_scores_matches_misses_and_false_fruits(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    gt_paths = []
    for index, centre in enumerate([(0.0, 0.0, 1.0), (0.5, 0.0, 1.0)]):
        mesh = sphere.copy()
        mesh.apply_translation(centre)
        gt_paths.append(tmp_path / f"gt{index}.ply")
        mesh.export(gt_paths[-1])
    groundtruth = GroundTruth(
        [_truth(1, (0.0, 0.0, 1.0), gt_paths[0]), _truth(2, (0.5, 0.0, 1.0), gt_paths[1])],
        None,
        None,
    )
    exact = sphere.copy()
    exact.apply_translation((0.0, 0.0, 1.0))
    far = sphere.copy()
    far.apply_translation((2.0, 0.0, 1.0))
    T_exact, T_far = np.eye(4), np.eye(4)
    T_exact[:3, 3], T_far[:3, 3] = (0.0, 0.0, 1.0), (2.0, 0.0, 1.0)
    records = [
        FruitRecord(
            10,
            "sweet_pepper",
            "converged",
            5,
            T_exact,
            1.0,
            exact.vertices,
            exact.faces,
            extra={"observed_fraction": 0.62, "contradicted_fraction": 0.03},
        ),
        FruitRecord(11, "sweet_pepper", "implausible", 5, T_far, 1.0, far.vertices, far.faces),
    ]
    write_run_results(tmp_path / "run", records)
    report = score_results(read_run_results(tmp_path / "run"), groundtruth)
    summary = report["summary"]
    assert (summary["matched_fruits"], summary["missed_fruits"], summary["false_fruits"]) == (
        1,
        1,
        1,
    )
    (row,) = report["fruits"]
    assert (row["gt_id"], row["pred_id"]) == (1, 10)
    assert row["chamfer_mm"] < 0.7  # sampling floor only
    assert row["fscore"] > 0.99
    assert row["rotation_error_deg"] < 1e-6 and row["translation_error_mm"] < 1e-6
    assert (row["observed_fraction"], row["contradicted_fraction"]) == (0.62, 0.03)
    assert summary["implausible_fruits"] == 1
    markdown = write_report(report, tmp_path / "eval").read_text()
    assert "1 of 2 true fruits matched (1 missed, 1 false" in markdown
    assert "completions reported implausible: 1 of 2." in markdown
    assert "| 1 | 10 | converged |" in markdown and markdown.rstrip().endswith("| 62 | 3 |")
