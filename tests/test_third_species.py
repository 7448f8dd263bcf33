"""A species fruitmap does not ship, end to end: a definition file -> a tiny prior trained on a
few shapes -> a worker started with --priors-dir lists it and completes it over gRPC; the same
file in-process; a definition derived from a folder of scans; a folder with no usable mesh.

The prior is tiny (a 2 x 32 decoder, 150 epochs on 3 ellipsoids, like completer_fixtures'), so
the tests check that the species is served everywhere, not how well it fits.
"""

from __future__ import annotations

import dataclasses
import json

import grpc
import pytest
import trimesh
import yaml
from completer_fixtures import TINY_ARCHITECTURE, sphere_input, tiny_training_config

from fruitmap.cli.main import main
from fruitmap.completer.request_codec import request_from_input
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings, load_settings
from fruitmap.priors.prior import ShapePrior
from fruitmap.rpc.status import error_info_from
from fruitmap.species import SPECIES
from fruitmap.species_definition import read_definition
from fruitmap.v1 import completer_pb2, completer_pb2_grpc

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

PLUM = {
    "name": "plum",
    "description": "test species",
    "radius_bound_m": 0.05,
    "clamp_distance_m": 0.06,
    "mesh_resolution_m": 0.002,
    "height_range_m": [0.03, 0.06],
    "diameter_range_m": [0.03, 0.06],
    "segmenter_classes": ["plum"],
    "density_kg_m3": 1050.0,
    "completer_defaults": {"latent_weight": 2e-4},
}
# Semi-axes (x, y, z) in metres of the training shapes: plums about the size of the test
# sphere of completer_fixtures (2 cm radius), which the completion below is given.
SEMI_AXES_M = [(0.021, 0.020, 0.019), (0.019, 0.019, 0.021), (0.022, 0.021, 0.021)]


def _ellipsoid(semi_axes) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.apply_scale(semi_axes)
    return mesh


def _train_tiny(definition, meshes):
    from fruitmap.priors.train import train_prior

    return train_prior(
        definition.name,
        meshes,
        source="test: 3 ellipsoids",
        config=tiny_training_config(),
        architecture=TINY_ARCHITECTURE,
        progress=False,
        definition=definition,
    )


@pytest.fixture(scope="module")
def priors_dir(tmp_path_factory):
    """A folder holding plum.pt, trained from the definition file plum.yaml beside it."""
    folder = tmp_path_factory.mktemp("priors")
    definition_file = folder / "plum.yaml"
    definition_file.write_text(yaml.safe_dump(PLUM))
    prior = _train_tiny(read_definition(definition_file), [_ellipsoid(a) for a in SEMI_AXES_M])
    prior.save(folder / "plum.pt")
    return folder


@pytest.fixture(scope="module")
def served(priors_dir):
    settings = CompleterSettings(
        host="127.0.0.1", port=0, grace_s=0.0, torch_threads=1, priors_dir=str(priors_dir)
    )
    server, _ = build_completer_server(settings)
    channel = grpc.insecure_channel(f"127.0.0.1:{server.port}")
    yield completer_pb2_grpc.CompleterServiceStub(channel)
    channel.close()
    server.stop(0)


def _plum_input():
    return dataclasses.replace(sphere_input(), species="plum")


def test_the_prior_file_is_self_contained(priors_dir):
    loaded = ShapePrior.load(priors_dir / "plum.pt")
    assert loaded.species == "plum"
    assert loaded.definition == read_definition(priors_dir / "plum.yaml")


def test_list_priors_shows_the_third_species_with_its_definition(served):
    priors = {p.species: p for p in served.ListPriors(completer_pb2.ListPriorsRequest()).priors}
    assert set(priors) == {"plum", *SPECIES}
    definition = json.loads(priors["plum"].species_definition_json)
    assert definition["name"] == "plum" and definition["density_kg_m3"] == 1050.0
    assert priors["plum"].radius_bound_m == 0.05
    shipped = json.loads(priors["strawberry"].species_definition_json)
    assert shipped["radius_bound_m"] == 0.04  # an older file: the shipped definition


def test_a_completion_of_the_third_species_runs_on_the_server(served):
    response = served.Complete(request_from_input(_plum_input(), request_id="plum"), timeout=120)
    assert response.species == "plum" and response.request_id == "plum"
    assert response.iterations >= 1 and response.scale > 0
    assert len(response.mesh.faces.data) > 0


def test_a_species_no_prior_serves_is_not_found_with_the_served_list(served):
    request = request_from_input(dataclasses.replace(_plum_input(), species="apricot"))
    with pytest.raises(grpc.RpcError) as caught:
        served.Complete(request, timeout=30)
    assert caught.value.code() == grpc.StatusCode.NOT_FOUND
    assert error_info_from(caught.value).reason == "UNKNOWN_SPECIES"
    for species in ("plum", *SPECIES):
        assert species in caught.value.details()


def test_the_same_file_completes_in_process(priors_dir, tmp_path, capsys):
    points = tmp_path / "points.ply"
    trimesh.PointCloud(_plum_input().points_world).export(points)
    out = tmp_path / "out"
    argv = ["complete", "--points", str(points), "--species", "plum", "--out", str(out)]
    fast = ["--max-iterations", "3", "--mesh-resolution-m", "0.004"]
    assert main([*argv, "--prior", str(priors_dir / "plum.pt"), *fast]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["species"] == "plum"
    assert result["parameters"]["latent_weight"] == 2e-4  # the definition's, not the default
    wrong = ["--points", str(points), "--species", "strawberry", "--out", str(out)]
    assert main(["complete", *wrong, "--prior", str(priors_dir / "plum.pt"), *fast]) == 1
    assert "PRIOR_SPECIES_MISMATCH" in capsys.readouterr().err


def test_priors_dir_comes_from_the_environment_and_the_config_file(tmp_path, monkeypatch):
    config = tmp_path / "fruitmap.yaml"
    config.write_text(yaml.safe_dump({"completer": {"priors_dir": "/from/file"}}))
    assert load_settings(CompleterSettings, str(config)).priors_dir == "/from/file"
    monkeypatch.setenv("FRUITMAP_COMPLETER_PRIORS_DIR", "/from/env")
    assert load_settings(CompleterSettings, str(config)).priors_dir == "/from/env"
    assert load_settings(CompleterSettings, str(config), priors_dir="/flag").priors_dir == "/flag"


def test_two_priors_of_one_species_in_the_folder_are_refused(priors_dir, tmp_path):
    from fruitmap.completer.prior_store import PriorStore
    from fruitmap.errors import InvalidArgumentError, NotFoundError

    for name in ("a.pt", "b.pt"):
        (tmp_path / name).write_bytes((priors_dir / "plum.pt").read_bytes())
    with pytest.raises(InvalidArgumentError) as caught:
        PriorStore.load(priors_dir=tmp_path)
    assert caught.value.reason == "DUPLICATE_PRIOR" and "a.pt" in caught.value.message
    with pytest.raises(NotFoundError):
        PriorStore.load(priors_dir=tmp_path / "missing")


# ---------------------------------------------------------------- prior train from scans


def _train_argv(species, meshes, out, *extra):
    fast = ["--epochs", "2", "--width", "16", "--layers", "2", "--no-progress", "--threads", "1"]
    where = ["--meshes", str(meshes), "--out", str(out)]
    return ["prior", "train", "--species", species, *where, *fast, *extra]


@pytest.fixture
def scans(tmp_path):
    """A folder of three apple-sized scans (PLY and OBJ, millimetres) and a note."""
    folder = tmp_path / "scans"
    folder.mkdir()
    for index, axes in enumerate([(36, 35, 33), (40, 39, 36), (38, 38, 34)]):
        suffix = ".ply" if index % 2 == 0 else ".obj"
        _ellipsoid(axes).export(folder / f"apple_{index}{suffix}")
    (folder / "notes.txt").write_text("three apples")
    return folder


def test_an_unshipped_species_gets_a_derived_definition_beside_the_prior(scans, tmp_path, capsys):
    out = tmp_path / "priors" / "apple.pt"
    assert main(_train_argv("apple", scans, out)) == 0
    written = tmp_path / "priors" / "apple.yaml"
    assert str(written) in capsys.readouterr().out
    derived = read_definition(written)
    assert ShapePrior.load(out).definition == derived
    # The largest scan (40 mm semi-axis) fits inside the bound with room to spare.
    assert 0.040 < derived.radius_bound_m <= 0.065
    assert derived.height_range_m[0] <= 0.066 and derived.height_range_m[1] >= 0.072
    assert derived.diameter_range_m[0] <= 0.070 and derived.diameter_range_m[1] >= 0.080
    assert derived.class_names == ("apple",)
    assert 0 < derived.clamp_distance_m <= 2 * derived.radius_bound_m
    # Not overwritten silently on a second run: the user may have edited it.
    assert main(_train_argv("apple", scans, out)) == 1
    assert "DEFINITION_EXISTS" in capsys.readouterr().err
    assert main(_train_argv("apple", scans, out, "--definition", str(written))) == 0


def test_a_given_definition_of_another_species_is_refused(scans, tmp_path, capsys):
    definition = tmp_path / "plum.yaml"
    definition.write_text(yaml.safe_dump(PLUM))
    out = tmp_path / "apple.pt"
    assert main(_train_argv("apple", scans, out, "--definition", str(definition))) == 1
    assert "PRIOR_SPECIES_MISMATCH" in capsys.readouterr().err
    assert not out.exists()


def test_a_folder_without_a_usable_mesh_lists_what_was_skipped(tmp_path, capsys):
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / "empty.ply").write_bytes(b"")
    (folder / "garbage.obj").write_text("this is not a mesh\n")
    sheet = trimesh.Trimesh(vertices=[[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], faces=[[0, 1, 2]])
    sheet.export(folder / "sheet.ply")
    (folder / "readme.md").write_text("scans")
    assert main(_train_argv("apple", folder, tmp_path / "apple.pt")) == 1
    err = capsys.readouterr().err
    assert "NO_USABLE_MESH" in err
    for name in ("empty.ply", "garbage.obj", "sheet.ply", "readme.md"):
        assert name in err
    assert "EMPTY_MESH" in err and "not a mesh file" in err
    assert not (tmp_path / "apple.pt").exists() and not (tmp_path / "apple.yaml").exists()


def test_an_empty_scan_folder_has_no_usable_mesh(tmp_path, capsys):
    (tmp_path / "none").mkdir()
    assert main(_train_argv("apple", tmp_path / "none", tmp_path / "apple.pt")) == 1
    assert "NO_USABLE_MESH" in capsys.readouterr().err


def test_a_few_bad_scans_are_skipped_and_named(scans, tmp_path, capsys):
    (scans / "empty.ply").write_bytes(b"")
    assert main(_train_argv("apple", scans, tmp_path / "apple.pt")) == 0
    captured = capsys.readouterr()
    assert "skipped empty.ply" in captured.err and "skipped notes.txt" in captured.err
    source = ShapePrior.load(tmp_path / "apple.pt").training["source"]
    assert "apple_0.ply" in source and "empty.ply" not in source
