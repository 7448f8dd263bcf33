"""The species a mapper knows (services/mapper/species_table.py): the shipped ones by default; a
third one from a definition file or from the definition inside a prior file, reaching the
segmenter classes, the tracker's largest height and the depth band; the options, config keys
and environment variables that give them (embedded run and mapper server); bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from mapper_scenes import Ball, camera_at, render

import fruitmap.cli.serve as serve_cli
from fruitmap.cli.main import build_parser, main
from fruitmap.config import MapperSettings, load_settings
from fruitmap.errors import InvalidArgumentError, NotFoundError
from fruitmap.mapper import mapper as mapper_module
from fruitmap.mapper.frame import CLASS_SPECIES, validate_frame
from fruitmap.mapper.mapper import Mapper, make_tracker
from fruitmap.mapper.settings import MapSettings
from fruitmap.mapper.species_table import SpeciesTable, mapper_species
from fruitmap.species import SPECIES, species_by_class
from fruitmap.species_definition import parse_definition

PLUM = {
    "name": "plum",
    "radius_bound_m": 0.05,
    "clamp_distance_m": 0.06,
    "mesh_resolution_m": 0.002,
    "height_range_m": [0.03, 0.06],
    "diameter_range_m": [0.03, 0.06],
    "segmenter_classes": ["plum", "prunus"],
}
PLUM_BALL = Ball((0.0, 0.0, 1.0), 0.03)  # 700 px masks: above the 400 a submap needs
XS = np.linspace(-0.1, 0.1, 8)


def _definition_file(folder: Path, file_name: str = "plum.yaml", **changes) -> Path:
    path = folder / file_name
    text = {**PLUM, **changes}
    path.write_text(json.dumps(text) if path.suffix == ".json" else yaml.safe_dump(text))
    return path


def _frames(class_name: str, xs=XS):
    """The plum ball passing the camera, each label of class `class_name`."""
    frames = []
    for index, x in enumerate(xs):
        frame, _ = render([PLUM_BALL], camera_at(x), index)
        frame.instance_classes = dict.fromkeys(frame.instance_classes, class_name)
        frames.append(frame)
    return frames


def _prior_file(path: Path, definition=None, species: str = "plum") -> Path:
    """An untrained tiny prior of `species` carrying `definition` (None: none), saved."""
    from fruitmap.priors.decoder import build_decoder
    from fruitmap.priors.prior import ShapePrior

    bounds = definition or parse_definition(PLUM, source="test")
    architecture = {
        "latent_size": 4,
        "hidden_width": 8,
        "hidden_layers": 2,
        "skip_layer": None,
        "radius_bound_m": bounds.radius_bound_m,
        "clamp_distance_m": bounds.clamp_distance_m,
    }
    prior = ShapePrior(
        species=species,
        decoder=build_decoder(architecture),
        latent_mean=np.zeros(4),
        latent_cov=np.eye(4),
        clamp_distance_m=bounds.clamp_distance_m,
        radius_bound_m=bounds.radius_bound_m,
        architecture=architecture,
        training={"source": "test: untrained"},
        definition=definition,
    )
    return prior.save(path)


def _plum():
    return parse_definition(PLUM, source="test")


# ---------------------------------------------------------------- the default


def test_the_default_table_is_the_shipped_species():
    table = SpeciesTable.shipped()
    assert table.names == tuple(SPECIES) and dict(table.definitions) == SPECIES
    assert dict(table.class_species) == species_by_class(SPECIES.values()) == CLASS_SPECIES
    assert table.max_fruit_height_m == {n: d.height_range_m[1] for n, d in SPECIES.items()}
    for name, definition in SPECIES.items():
        assert table.radius_bound_m(name) == definition.radius_bound_m
    with pytest.raises(NotFoundError) as caught:
        table.radius_bound_m("plum")
    assert caught.value.reason == "UNKNOWN_SPECIES"
    assert mapper_species() == table  # no files, no folder: the shipped ones
    mapper = Mapper()
    assert mapper.species == table
    assert mapper._tracker._tracker.max_fruit_height_m == table.max_fruit_height_m
    assert make_tracker(MapSettings())._tracker.max_fruit_height_m == table.max_fruit_height_m


# ---------------------------------------------------------------- a third species


@pytest.mark.numeric  # the fruit comes out of fusion and tracking
def test_a_definition_file_lets_the_mapper_map_a_third_species(tmp_path):
    table = mapper_species([_definition_file(tmp_path)])
    assert table.names == (*SPECIES, "plum")
    assert table.class_species["prunus"] == table.class_species["plum"] == "plum"
    assert table.class_species["capsicum"] == "sweet_pepper"  # the shipped ones stay

    mapper = Mapper(species=table)
    reports = [mapper.integrate(frame) for frame in _frames("prunus")]
    assert all(len(r.fruit_of_label) == 1 for r in reports)
    mapper.close(wait=False)
    (fruit,) = mapper.fruits()
    assert fruit.species == "plum" and fruit.sightings == len(XS)
    (frame,) = _frames("plum", XS[:1])
    assert set(validate_frame(frame, table.class_species).values()) == {"plum"}

    # Without it the same frame is an unknown class, and changes nothing.
    shipped = Mapper()
    with pytest.raises(InvalidArgumentError) as caught:
        shipped.integrate(_frames("prunus", XS[:1])[0])
    assert caught.value.reason == "UNKNOWN_CLASS" and "capsicum" in caught.value.message
    assert shipped.frames_integrated == 0 and shipped.map.submaps == {}


@pytest.mark.numeric  # the fruit comes out of fusion and tracking
def test_the_tracker_and_the_depth_band_use_the_extra_species_values(tmp_path, monkeypatch):
    table = mapper_species([_definition_file(tmp_path, height_range_m=[0.03, 0.055])])
    mapper = Mapper(MapSettings(fruit_depth_band=0.5), species=table)
    assert mapper._tracker._tracker.max_fruit_height_m["plum"] == 0.055
    assert mapper._tracker._tracker.max_fruit_height_m["sweet_pepper"] == 0.12
    bands, surface_pixels = [], mapper_module.fruit_surface_pixels

    def recording(mask, depth, band_m):
        bands.append(band_m)
        return surface_pixels(mask, depth, band_m)

    monkeypatch.setattr(mapper_module, "fruit_surface_pixels", recording)
    for frame in _frames("prunus", XS[:4]):
        mapper.integrate(frame)
    assert len(bands) == 4 and bands == [pytest.approx(0.5 * 0.05)] * 4


def test_a_definition_of_a_shipped_name_replaces_it(tmp_path):
    pepper = SPECIES["sweet_pepper"].with_values(radius_bound_m=0.09, segmenter_classes=["paprika"])
    path = tmp_path / "sweet_pepper.yaml"
    path.write_text(pepper.to_yaml())
    table = mapper_species([path])
    assert table.names == tuple(SPECIES)  # replaced in place, nothing added
    assert table.radius_bound_m("sweet_pepper") == 0.09
    assert table.class_species["paprika"] == "sweet_pepper"
    assert "capsicum" not in table.class_species  # the whole definition is replaced
    assert table.definition("strawberry") == SPECIES["strawberry"]


def test_a_priors_folder_gives_the_definitions_its_prior_files_carry(tmp_path):
    folder = tmp_path / "priors"
    _prior_file(folder / "plum.pt", _plum())
    _prior_file(folder / "strawberry.pt", None, species="strawberry")  # none: the shipped one
    table = mapper_species(priors_dir=folder)
    assert table.names == (*SPECIES, "plum")
    assert table.definition("plum") == _plum()
    assert table.definition("strawberry") == SPECIES["strawberry"]
    # A definition file of the same name wins over the prior file's.
    file = _definition_file(tmp_path, height_range_m=[0.03, 0.05])
    assert mapper_species([file], folder).max_fruit_height_m["plum"] == 0.05

    # The in-process completer of the same folder serves the prior.
    from fruitmap.mapper.completers import InProcessCompleter, make_completer

    assert InProcessCompleter(priors_dir=str(folder))._prior("plum").species == "plum"
    assert make_completer(None, priors_dir=str(folder))._priors_dir == str(folder)


# ---------------------------------------------------------------- options, settings, servers


def test_serve_mapper_options_config_and_environment_reach_the_settings(tmp_path, monkeypatch):
    plum, other = _definition_file(tmp_path), _definition_file(tmp_path, "other.json")
    seen = {}
    monkeypatch.setattr("fruitmap.mapper.server.serve", lambda settings: seen.update(s=settings))
    monkeypatch.setattr(serve_cli, "_configure_logging", lambda *_: None)
    args = build_parser().parse_args(
        ["serve", "mapper", "--species-definition", str(plum), "--species-definition",
         str(other), "--priors-dir", str(tmp_path / "priors")]
    )  # fmt: skip
    assert args.func(args) == 0
    assert seen["s"].species_definitions == [str(plum), str(other)]
    assert seen["s"].priors_dir == str(tmp_path / "priors")

    assert load_settings(MapperSettings).species_definitions == []
    assert load_settings(MapperSettings).priors_dir == ""
    config = tmp_path / "config.yaml"
    config.write_text(
        yaml.safe_dump({"mapper": {"species_definitions": [str(plum)], "priors_dir": "/p"}})
    )
    from_file = load_settings(MapperSettings, str(config))
    assert (from_file.species_definitions, from_file.priors_dir) == ([str(plum)], "/p")
    monkeypatch.setenv("FRUITMAP_MAPPER_SPECIES_DEFINITIONS", json.dumps([str(other)]))
    monkeypatch.setenv("FRUITMAP_MAPPER_PRIORS_DIR", "/q")
    from_env = load_settings(MapperSettings, str(config))
    assert (from_env.species_definitions, from_env.priors_dir) == ([str(other)], "/q")
    flags = load_settings(MapperSettings, str(config), species_definitions=[str(plum)])
    assert flags.species_definitions == [str(plum)]

    from fruitmap.mapper.server import species_of

    assert species_of(from_file.model_copy(update={"priors_dir": ""})).names == (*SPECIES, "plum")


@pytest.mark.numeric  # the fruit comes out of fusion and tracking
def test_a_mapper_server_with_a_definition_file_maps_the_third_species(tmp_path):
    from fruitmap.clients.mapper_client import MapperClient
    from fruitmap.mapper.frame_codec import frame_to_proto
    from fruitmap.mapper.server import build_mapper_server
    from fruitmap.rpc.arrays import intrinsics_to_proto
    from fruitmap.v1 import mapper_pb2

    frames = _frames("prunus")
    messages = [frame_to_proto(frame) for frame in frames]
    intrinsics = intrinsics_to_proto(frames[0].K, *frames[0].depth_m.shape[::-1])

    def stream(settings):
        server, _ = build_mapper_server(settings)
        try:
            with MapperClient(f"127.0.0.1:{server.port}") as client:
                client.create_session(session_id="s", intrinsics=intrinsics)
                acks = []
                client.stream_frames("s", lambda after: iter(messages), on_ack=acks.append)
                client.close_session("s", wait_for_completion=False)
                return acks, client.list_fruits("s")
        finally:
            server.stop(0)

    base = {"host": "127.0.0.1", "port": 0, "grace_s": 0.5, "completers": ["none"]}
    acks, fruits = stream(
        MapperSettings(**base, species_definitions=[str(_definition_file(tmp_path))])
    )
    assert [a.status for a in acks] == [mapper_pb2.FRAME_STATUS_INTEGRATED] * len(frames)
    assert [f.species for f in fruits] == ["plum"]
    acks, fruits = stream(MapperSettings(**base))
    assert {a.reason for a in acks} == {"UNKNOWN_CLASS"} and fruits == []


def test_fruitmap_run_takes_the_species_options_to_the_mapper_and_the_completer(
    tmp_path, monkeypatch
):
    import torch

    from fruitmap.mapper import completers, pipeline

    seen = {}

    def run_sequence(folder, out, **options):
        seen["species"] = options["species"]
        return pipeline.RunSummary(Path(out), 0, 0, {}, 0, 1.0, 1.0)

    def make_completer(addresses, **options):
        seen["completer"] = (addresses, options["priors_dir"])
        return completers.NoCompleter()

    monkeypatch.setattr(pipeline, "run_sequence", run_sequence)
    monkeypatch.setattr(completers, "make_completer", make_completer)
    monkeypatch.setattr(torch, "set_num_threads", lambda n: None)
    folder = tmp_path / "priors"
    _prior_file(folder / "plum.pt", _plum())
    apple = _definition_file(tmp_path, "apple.yaml", name="apple", segmenter_classes=["malus"])
    base = ["run", "--dataset", str(tmp_path / "seq"), "--out", str(tmp_path / "out")]
    assert main([*base, "--priors-dir", str(folder), "--species-definition", str(apple)]) == 0
    assert seen["species"].names == (*SPECIES, "plum", "apple")
    assert seen["completer"] == (None, str(folder))
    assert main([*base, "--no-completion"]) == 0
    assert seen["species"] == SpeciesTable.shipped()


def test_run_through_a_mapper_server_refuses_the_species_options(tmp_path, capsys):
    base = ["run", "--dataset", "seq", "--out", str(tmp_path / "o"), "--mapper", "x:1"]
    assert main([*base, "--priors-dir", str(tmp_path)]) == 1
    assert "--priors-dir does not go with --mapper" in capsys.readouterr().err
    assert main([*base, "--species-definition", "plum.yaml"]) == 1
    assert "[BAD_ARG]" in capsys.readouterr().err


# ---------------------------------------------------------------- bad inputs


def test_a_bad_definition_file_is_named(tmp_path, capsys):
    broken = _definition_file(tmp_path, "broken.yaml", radius_bound_m=-1.0)
    unreadable = tmp_path / "unreadable.yaml"
    unreadable.write_text("name: [plum\n")
    for path in (broken, unreadable, tmp_path / "missing.yaml"):
        with pytest.raises(InvalidArgumentError) as caught:
            mapper_species([path])
        assert caught.value.reason == "BAD_SPECIES_DEFINITION" and str(path) in caught.value.message
    with pytest.raises(InvalidArgumentError) as caught:
        mapper_species([broken])
    assert "radius_bound_m" in caught.value.message

    # A mapper server does not start with it, and says why.
    from fruitmap.mapper.server import build_mapper_server

    settings = MapperSettings(port=0, completers=["none"], species_definitions=[str(broken)])
    with pytest.raises(InvalidArgumentError, match=r"broken\.yaml"):
        build_mapper_server(settings)


def test_two_different_definitions_of_one_species_are_a_duplicate(tmp_path):
    first = _definition_file(tmp_path, "a.yaml")
    second = _definition_file(tmp_path, "b.yaml", radius_bound_m=0.06)
    with pytest.raises(InvalidArgumentError) as caught:
        mapper_species([first, second])
    assert caught.value.reason == "DUPLICATE_SPECIES"
    assert "a.yaml" in caught.value.message and "b.yaml" in caught.value.message
    same = _definition_file(tmp_path, "same.json")  # the same definition twice is one
    assert mapper_species([first, same]).names == (*SPECIES, "plum")


def test_bad_priors_folders_are_named(tmp_path):
    with pytest.raises(NotFoundError) as caught:
        mapper_species(priors_dir=tmp_path / "missing")
    assert caught.value.reason == "PRIORS_DIR_NOT_FOUND"

    twice = tmp_path / "twice"
    _prior_file(twice / "a.pt", _plum())
    _prior_file(twice / "b.pt", _plum())
    with pytest.raises(InvalidArgumentError) as caught:
        mapper_species(priors_dir=twice)
    assert caught.value.reason == "DUPLICATE_PRIOR" and "a.pt" in caught.value.message

    not_a_prior = tmp_path / "not_a_prior"
    not_a_prior.mkdir()
    (not_a_prior / "x.pt").write_bytes(b"not a prior")
    with pytest.raises(InvalidArgumentError) as caught:
        mapper_species(priors_dir=not_a_prior)
    assert caught.value.reason == "BAD_PRIOR_FILE" and "x.pt" in caught.value.message

    # A prior of a species that is not shipped and carries no definition needs one given.
    undefined = tmp_path / "undefined"
    _prior_file(undefined / "plum.pt", None)
    with pytest.raises(InvalidArgumentError) as caught:
        mapper_species(priors_dir=undefined)
    assert caught.value.reason == "BAD_SPECIES_DEFINITION" and "plum.pt" in caught.value.message
    given = mapper_species([_definition_file(tmp_path)], undefined)
    assert given.definition("plum") == _plum()


def test_the_in_process_completer_takes_the_definition_files_too(tmp_path):
    from fruitmap.mapper.completers import InProcessCompleter
    from fruitmap.mapper.species_table import definitions_from_files
    from fruitmap.priors.prior import definition_of

    undefined = tmp_path / "undefined"
    _prior_file(undefined / "plum.pt", None)
    definitions = tuple(definitions_from_files([_definition_file(tmp_path)]))
    completer = InProcessCompleter(priors_dir=str(undefined), definitions=definitions)
    assert definition_of(completer._prior("plum")) == _plum()  # not UNKNOWN_SPECIES
    # A file of the same species wins over the prior's own definition in the completer too.
    folder = tmp_path / "priors"
    _prior_file(folder / "plum.pt", _plum())
    taller = tuple(
        definitions_from_files([_definition_file(tmp_path, height_range_m=[0.03, 0.05])])
    )
    served = InProcessCompleter(priors_dir=str(folder), definitions=taller)._prior("plum")
    assert definition_of(served).height_range_m == (0.03, 0.05)
    # A definition that is not the prior's (another radius bound) is refused, not used.
    wider = _plum().with_values(radius_bound_m=0.07)
    wrong = InProcessCompleter(priors_dir=str(folder), definitions=(wider,))
    with pytest.raises(InvalidArgumentError) as caught:
        wrong._prior("plum")
    assert caught.value.reason == "PRIOR_SPECIES_MISMATCH"
