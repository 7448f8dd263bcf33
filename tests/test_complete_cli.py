"""`fruitmap complete`: mesh.ply and result.json of the contract, in-process and via --server."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from completer_fixtures import (
    SPECIES,
    SPHERE_CENTRE,
    sphere_input,
    train_tiny_prior,
    write_sphere_sequence,
)

from fruitmap.cli.main import main
from fruitmap.species import species_info

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

CONTRACT_KEYS = {
    "species",
    "T_world_object",
    "scale",
    "latent",
    "iterations",
    "converged",
    "time_s",
    "status",
    "term_costs",
    "timings",
    "observed_fraction",
    "contradicted_fraction",
}
FAST = ["--max-iterations", "3", "--mesh-resolution-m", "0.004"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """(prior file, points PLY, sequence folder) of the test sphere, labelled 3 in frames 1-3."""
    folder = tmp_path_factory.mktemp("cli")
    prior = train_tiny_prior(folder / "strawberry.pt")
    points = folder / "points.ply"
    trimesh.PointCloud(sphere_input().points_world).export(points)
    write_sphere_sequence(folder / "seq", [0, 3, 3, 3])
    return folder / "strawberry.pt", points, folder / "seq", prior


def _complete(files, out, *extra) -> int:
    prior, points, _, _ = files
    argv = ["complete", "--points", str(points), "--species", SPECIES, "--out", str(out)]
    return main([*argv, "--prior", str(prior), *FAST, *extra])


def _check_outputs(out) -> dict:
    result = json.loads((out / "result.json").read_text())
    assert set(result) >= CONTRACT_KEYS
    assert result["species"] == SPECIES
    T = np.array(result["T_world_object"])
    assert T.shape == (4, 4)
    assert np.cbrt(np.linalg.det(T[:3, :3])) == pytest.approx(result["scale"], rel=1e-6)
    assert len(result["latent"]) == 32
    assert isinstance(result["converged"], bool) and result["time_s"] > 0
    assert 0.0 <= result["observed_fraction"] <= 1.0
    assert 0.0 <= result["contradicted_fraction"] <= 1.0
    mesh = trimesh.load(out / "mesh.ply", process=False)
    assert len(mesh.faces) > 0
    # World frame: the mesh sits at the fruit (1 m from the origin), around the fitted centre.
    assert np.linalg.norm(mesh.vertices.mean(axis=0) - SPHERE_CENTRE) < 0.05
    _check_size(result, mesh)
    return result


def _check_size(result: dict, mesh) -> None:
    """result.json's `size` is the size of mesh.ply in the fitted object frame."""
    from fruitmap.geometry.fruit_size import fruit_size

    size = result["size"]
    assert set(size) == {"height_m", "equatorial_diameter_m", "volume_m3", "volume_watertight",
                         "mass_kg", "diameter_range_m"}  # fmt: skip
    measured = fruit_size(mesh.vertices, mesh.faces, np.array(result["T_world_object"]))
    assert size["height_m"] == pytest.approx(measured.height_m, rel=1e-6)
    assert size["equatorial_diameter_m"] == pytest.approx(measured.equatorial_diameter_m, rel=1e-6)
    assert size["volume_m3"] == pytest.approx(measured.volume_m3, rel=1e-5)
    assert size["volume_watertight"] is True


def test_complete_with_views_in_process(files, tmp_path):
    _, _, seq, _ = files
    assert _complete(files, tmp_path, "--views", str(seq), "--instance", "3") == 0
    result = _check_outputs(tmp_path)
    assert result["views"] == 3 and result["server"] is None and result["device"] == "cpu"
    assert result["iterations"] <= 3


def test_complete_points_only(files, tmp_path):
    assert _complete(files, tmp_path) == 0
    result = _check_outputs(tmp_path)
    assert result["views"] == 0
    assert result["parameters"]["foreground_pixels"] == 100  # the default preset
    # Unset fields are recorded with the species' defaults they took, not as null.
    defaults = species_info(result["species"]).completer_defaults
    assert result["parameters"]["latent_weight"] == defaults.latent_weight


def test_complete_paper_preset_is_recorded(files, tmp_path):
    _, _, seq, _ = files
    views = ["--views", str(seq), "--instance", "3"]
    assert _complete(files, tmp_path, *views, "--preset", "paper") == 0
    parameters = _check_outputs(tmp_path)["parameters"]
    assert (parameters["foreground_pixels"], parameters["ray_samples"]) == (300, 30)
    assert parameters["latent_weight"] == 0.0005


def test_complete_param_overrides_any_api_parameter(files, tmp_path):
    _, _, seq, _ = files
    views = ["--views", str(seq), "--instance", "3"]
    overrides = ["--param", "restart_below_coverage=0", "--param", "max_contradicted_excess=1"]
    overrides += ["--param", "use_mask_term=false", "--param", "rotation_hypotheses=1"]
    assert _complete(files, tmp_path, *views, *overrides) == 0
    parameters = _check_outputs(tmp_path)["parameters"]
    assert parameters["restart_below_coverage"] == 0.0
    assert parameters["max_contradicted_excess"] == 1.0
    assert parameters["use_mask_term"] is False and parameters["rotation_hypotheses"] == 1


def test_complete_through_a_server_matches_in_process(files, tmp_path):
    from fruitmap.completer.prior_store import PriorStore
    from fruitmap.completer.server import build_completer_server
    from fruitmap.config import CompleterSettings

    _, _, seq, prior = files
    settings = CompleterSettings(host="127.0.0.1", port=0, grace_s=0.0)
    server, _ = build_completer_server(settings, PriorStore({SPECIES: prior}))
    try:
        address = f"127.0.0.1:{server.port}"
        views = ["--views", str(seq), "--instance", "3"]
        assert _complete(files, tmp_path / "remote", *views, "--server", address) == 0
    finally:
        server.stop(0)
    assert _complete(files, tmp_path / "local", *views) == 0
    remote = _check_outputs(tmp_path / "remote")
    local = _check_outputs(tmp_path / "local")
    assert remote["server"] == address
    np.testing.assert_allclose(remote["T_world_object"], local["T_world_object"], atol=1e-5)
    for key in ("height_m", "equatorial_diameter_m", "volume_m3"):
        assert remote["size"][key] == pytest.approx(local["size"][key], rel=1e-4)
    assert remote["iterations"] == local["iterations"]


def test_complete_a_map_fruit_with_the_views_its_tracking_names(files, tmp_path):
    _, _, seq, _ = files
    tracking = tmp_path / "tracking.json"
    # Map fruit 7 of a run of SEQ had label 3 in frames 1 and 2 (not in frame 3).
    tracking.write_text(json.dumps({"fruits": {"7": [[1, 3], [2, 3]]}}))
    views = ["--views", str(seq), "--instance", "7", "--tracking", str(tracking)]
    assert _complete(files, tmp_path / "out", *views) == 0
    assert _check_outputs(tmp_path / "out")["views"] == 2


@pytest.mark.parametrize(
    ("extra", "reason"),
    [
        (["--views", "SEQ", "--instance", "8", "--tracking", "TRACKING"], "INSTANCE_NOT_FOUND"),
        (["--views", "SEQ", "--instance", "7", "--tracking", "SEQ/camera.json"], "BAD_TRACKING"),
        (
            ["--views", "SEQ", "--instance", "7", "--tracking", "TRACKING", "--groundtruth-ids"],
            "BAD_ARG",
        ),
        (["--views", "SEQ"], "BAD_ARG"),  # --views without --instance
        (["--views", "SEQ", "--instance", "9"], "INSTANCE_NOT_FOUND"),
        (["--views", "/nonexistent/seq", "--instance", "3"], "SEQUENCE_NOT_FOUND"),
        (["--max-iterations", "0"], "BAD_PARAMETER"),
        (["--param", "no_such_parameter=1"], "BAD_ARG"),
        (["--param", "max_iterations"], "BAD_ARG"),  # no value
        (["--param", "max_iterations=many"], "BAD_ARG"),
        (["--param", "use_mask_term=maybe"], "BAD_ARG"),
        (["--param", "max_contradicted_excess=2"], "BAD_PARAMETER"),  # the codec's range
        (["--param", "max_iterations=-1"], "BAD_PARAMETER"),  # negative for a uint32 field
        (["--param", "seed=99999999999"], "BAD_PARAMETER"),  # beyond uint32
    ],
)
def test_complete_user_errors_exit_1_with_reason(files, tmp_path, capsys, extra, reason):
    _, _, seq, _ = files
    tracking = tmp_path / "tracking.json"
    tracking.write_text(json.dumps({"fruits": {"7": [[1, 3]]}}))
    extra = [value.replace("SEQ", str(seq)).replace("TRACKING", str(tracking)) for value in extra]
    assert _complete(files, tmp_path, *extra) == 1
    assert f"[{reason}]" in capsys.readouterr().err
    assert not (tmp_path / "result.json").exists()


def test_complete_too_few_points(files, tmp_path, capsys):
    prior, _, _, _ = files
    points = tmp_path / "few.ply"
    trimesh.PointCloud(sphere_input().points_world[:10]).export(points)
    argv = ["complete", "--points", str(points), "--species", SPECIES, "--out", str(tmp_path)]
    assert main([*argv, "--prior", str(prior)]) == 1
    assert "[TOO_FEW_POINTS]" in capsys.readouterr().err


def test_complete_missing_points_file(files, tmp_path, capsys):
    argv = ["complete", "--points", str(tmp_path / "no.ply"), "--species", SPECIES]
    assert main([*argv, "--out", str(tmp_path)]) == 1
    assert "[FILE_NOT_FOUND]" in capsys.readouterr().err
