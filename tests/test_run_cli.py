"""`fruitmap run` and `fruitmap eval` on a small synthetic row: the contract's files, scores."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from fruitmap.cli.main import main
from fruitmap.geometry.fruit_size import fruit_size
from fruitmap.synth.pipeline import SynthConfig, generate_sequence

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


@pytest.fixture(scope="module")
def row(tmp_path_factory):
    folder = tmp_path_factory.mktemp("row") / "seq"
    generate_sequence(SynthConfig(out=folder, n_fruits=3, n_frames=30, seed=4))
    return folder


def test_run_writes_the_contract_files_and_every_fruit_has_a_mesh(row, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--dataset", str(row), "--out", str(out), "--threads", "1"]) == 0
    fruits = json.loads((out / "fruits.json").read_text())
    assert len(fruits) >= 2
    for fruit in fruits:
        assert {"id", "species", "T_world_object", "scale", "mesh", "status", "observations"} <= (
            set(fruit)
        )
        assert fruit["status"] in ("completed", "implausible"), fruit["status_message"]
        assert fruit["mesh"] == f"meshes/{fruit['id']}.ply" and fruit["observations"] >= 3
        mesh = trimesh.load(out / fruit["mesh"], force="mesh")
        T = np.array(fruit["T_world_object"])
        # World frame: the mesh lies around the fruit's pose.
        assert np.linalg.norm(mesh.vertices.mean(axis=0) - T[:3, 3]) < 0.03
        assert np.cbrt(np.linalg.det(T[:3, :3])) == pytest.approx(fruit["scale"], rel=1e-6)
        assert (out / "observations" / f"{fruit['id']}.ply").is_file()
        # The size of that mesh in the fruit's object frame (docs/completer.md, "Fruit size").
        measured = fruit_size(mesh.vertices, mesh.faces, T)
        assert fruit["size"]["height_m"] == pytest.approx(measured.height_m, rel=1e-5)
        assert fruit["size"]["equatorial_diameter_m"] == pytest.approx(
            measured.equatorial_diameter_m, rel=1e-5
        )
        assert fruit["size"]["volume_m3"] > 0
    background = trimesh.load(out / "background.ply", force="mesh")
    assert len(background.faces) > 1000 and background.visual.vertex_colors.shape[1] == 4
    tracking = json.loads((out / "tracking.json").read_text())
    assert set(tracking["fruits"]) == {str(f["id"]) for f in fruits}
    run_info = json.loads((out / "run.json").read_text())
    assert run_info["frames"] == 30 and run_info["settings"]["fruit_voxel_m"] == 0.003
    assert "fps ingest" in capsys.readouterr().out


def test_eval_scores_the_mapper_next_to_the_perfect_tracker(row, tmp_path, capsys):
    out = tmp_path / "eval"
    argv = ["eval", "--dataset", str(row), "--out", str(out), "--threads", "1", "--no-oracle"]
    assert main(argv) == 0
    report = json.loads((out / "report.json").read_text())
    assert set(report) == {"dataset", "run", "perfect_tracking"}
    for name in ("run", "perfect_tracking"):
        tracking = report[name]["tracking"]
        assert tracking["true_fruits"] >= 2
        assert tracking["merges"] == tracking["false_fruits"] == 0
        assert report[name]["completion"]["summary"]["matched_fruits"] >= 2
    assert report["perfect_tracking"]["tracking"]["splits"] == 0
    text = (out / "report.md").read_text()
    assert "| splits |" in text and "mapper, perfect tracking" in text
    assert "report:" in capsys.readouterr().out


def test_map_params_are_checked(row, tmp_path, capsys):
    base = ["run", "--dataset", str(row), "--out", str(tmp_path / "o")]
    assert main([*base, "--map-param", "fruit_voxel=0.01"]) == 1
    assert "[BAD_ARG]" in capsys.readouterr().err
    assert main([*base, "--map-param", "fruit_voxel_m=1"]) == 1
    assert "[BAD_MAP_SETTING]" in capsys.readouterr().err
    assert main([*base, "--map-param", "min_depth_m=2", "--no-completion"]) == 1
    assert "min_depth_m must be below max_depth_m" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_run_with_remote_completers_writes_what_the_embedded_run_writes(row, tmp_path):
    from fruitmap.completer.prior_store import PriorStore
    from fruitmap.completer.server import build_completer_server
    from fruitmap.config import CompleterSettings
    from fruitmap.evaluation.metrics import chamfer_distance_mm

    servers = [
        build_completer_server(
            CompleterSettings(host="127.0.0.1", port=0, grace_s=0.0), PriorStore.load()
        )[0]
        for _ in range(2)
    ]
    try:
        addresses = ",".join(f"127.0.0.1:{server.port}" for server in servers)
        argv = ["run", "--dataset", str(row), "--out", str(tmp_path / "remote")]
        assert main([*argv, "--completer", addresses, "--workers", "2"]) == 0
    finally:
        for server in servers:
            server.stop(0)
    # One torch thread, as a worker runs (2 would take another numeric path).
    local_argv = ["run", "--dataset", str(row), "--out", str(tmp_path / "local")]
    assert main([*local_argv, "--threads", "1"]) == 0
    remote = json.loads((tmp_path / "remote" / "fruits.json").read_text())
    local = json.loads((tmp_path / "local" / "fruits.json").read_text())
    assert [f["id"] for f in remote] == [f["id"] for f in local]
    for a, b in zip(remote, local, strict=True):
        assert a["status"] == b["status"] and a["observations"] == b["observations"]
        mesh_a = trimesh.load(tmp_path / "remote" / a["mesh"], force="mesh")
        mesh_b = trimesh.load(tmp_path / "local" / b["mesh"], force="mesh")
        # The same input either way (the embedded completer takes it through the wire format).
        np.testing.assert_allclose(a["T_world_object"], b["T_world_object"], atol=1e-5)
        assert chamfer_distance_mm(mesh_a.sample(3000, seed=0), mesh_b.sample(3000, seed=0)) < 0.1


def test_run_through_a_mapper_server_writes_what_the_embedded_run_writes(row, tmp_path):
    from fruitmap.config import MapperSettings
    from fruitmap.evaluation.metrics import chamfer_distance_mm
    from fruitmap.mapper.server import build_mapper_server

    server, _ = build_mapper_server(MapperSettings(host="127.0.0.1", port=0, grace_s=0.5))
    try:
        argv = ["run", "--dataset", str(row), "--out", str(tmp_path / "served")]
        assert main([*argv, "--mapper", f"127.0.0.1:{server.port}"]) == 0
    finally:
        server.stop(0)
    local_argv = ["run", "--dataset", str(row), "--out", str(tmp_path / "local")]
    assert main([*local_argv, "--threads", "1"]) == 0
    served = json.loads((tmp_path / "served" / "fruits.json").read_text())
    local = json.loads((tmp_path / "local" / "fruits.json").read_text())
    assert [(f["id"], f["status"], f["observations"]) for f in served] == [
        (f["id"], f["status"], f["observations"]) for f in local
    ]
    for name in ("tracking.json", "background.ply"):
        assert (tmp_path / "served" / name).is_file()
    for a, b in zip(served, local, strict=True):
        mesh_a = trimesh.load(tmp_path / "served" / a["mesh"], force="mesh")
        mesh_b = trimesh.load(tmp_path / "local" / b["mesh"], force="mesh")
        assert chamfer_distance_mm(mesh_a.sample(3000, seed=0), mesh_b.sample(3000, seed=0)) < 0.1


def test_run_through_a_mapper_refuses_options_the_mapper_decides(row, tmp_path, capsys):
    argv = ["run", "--dataset", str(row), "--out", str(tmp_path / "o"), "--mapper", "x:1"]
    assert main([*argv, "--completer", "y:2"]) == 1
    assert "[BAD_ARG]" in capsys.readouterr().err
