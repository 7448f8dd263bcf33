"""Species definitions as data: the shipped files hold the constants the method used before they
were files, impossible values are rejected naming the field, a prior file carries its
definition, the species CLI, and segmenter classes mapped to species."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from fruitmap.cli.main import main
from fruitmap.completer.parameters import CompletionParams
from fruitmap.errors import InvalidArgumentError, NotFoundError
from fruitmap.mapper.frame import MapperFrame, species_for_class, validate_frame
from fruitmap.priors.decoder import SdfDecoder
from fruitmap.priors.prior import ShapePrior, check_species, definition_of
from fruitmap.species import SPECIES, species_by_class, species_info
from fruitmap.species_definition import parse_definition, read_definition, write_definition

# The constants fruitmap/species.py held before species were data (the accuracy benchmarks
# rest on them: every number must stay as it was).
BEFORE = {
    "sweet_pepper": dict(
        radius_bound_m=0.08,
        clamp_distance_m=0.1,
        height_range_m=(0.060, 0.120),
        completer_defaults=CompletionParams(
            mesh_resolution_m=0.002,
            surface_huber_m=0.005,
            latent_weight=3e-5,
            relative_decrease_tolerance=1e-2,
            hypothesis_iterations=2,
            restart_below_coverage=0.2,  # decision 027
        ),
    ),
    "strawberry": dict(
        radius_bound_m=0.04,
        clamp_distance_m=0.05,
        height_range_m=(0.020, 0.050),
        completer_defaults=CompletionParams(
            mesh_resolution_m=0.001,
            surface_huber_m=0.003,
            latent_weight=2e-4,
            view_consistency=True,
            restart_below_coverage=0.4,
        ),
    ),
}

PLUM = {
    "name": "plum",
    "radius_bound_m": 0.05,
    "clamp_distance_m": 0.06,
    "mesh_resolution_m": 0.002,
    "height_range_m": [0.03, 0.07],
    "diameter_range_m": [0.03, 0.07],
    "segmenter_classes": ["plum", "prunus"],
    "density_kg_m3": 1050.0,
    "completer_defaults": {"latent_weight": 2e-4},
}


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_shipped_definitions_hold_the_constants_of_before(name):
    info = species_info(name)
    before = BEFORE[name]
    assert info.name == name
    assert info.radius_bound_m == before["radius_bound_m"]
    assert info.clamp_distance_m == before["clamp_distance_m"]
    assert info.height_range_m == before["height_range_m"]
    assert info.completer_defaults == before["completer_defaults"]
    assert info.completer_defaults.overrides() == before["completer_defaults"].overrides()
    assert info.mesh_resolution_m == before["completer_defaults"].mesh_resolution_m
    # The scale and tilt bounds the completer hard-coded before (plausibility, decision 017).
    assert info.plausible_scale_factors == (0.85, 1.15)
    assert info.admissible_scale_factors == (0.75, 1.25)
    assert info.max_tilt_deg == 60.0
    assert info.density_kg_m3 is None


def test_the_paper_species_come_first_in_its_order():
    assert list(SPECIES)[:2] == ["sweet_pepper", "strawberry"]


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_a_definition_survives_its_file(tmp_path, name):
    for suffix in (".yaml", ".json"):
        path = write_definition(species_info(name), tmp_path / f"{name}{suffix}")
        assert read_definition(path) == species_info(name)


def test_mesh_step_is_read_by_the_completer_from_the_top_level_field():
    plum = parse_definition(PLUM, source="test")
    assert plum.completer_defaults.mesh_resolution_m == 0.002
    assert plum.completer_defaults.overrides() == {
        "latent_weight": 2e-4,
        "mesh_resolution_m": 0.002,
    }
    assert "mesh_resolution_m" not in plum.document()["completer_defaults"]


def _with(**changes):
    data = json.loads(json.dumps(PLUM))
    for key, value in changes.items():
        if value is _DROP:
            data.pop(key)
        else:
            data[key] = value
    return data


_DROP = object()

BAD = [
    ("negative radius", {"radius_bound_m": -0.05}, "radius_bound_m"),
    ("zero radius", {"radius_bound_m": 0.0}, "radius_bound_m"),
    ("radius not a number", {"radius_bound_m": "big"}, "radius_bound_m"),
    ("zero clamp", {"clamp_distance_m": 0}, "clamp_distance_m"),
    ("clamp beyond 2 R", {"clamp_distance_m": 0.2}, "clamp_distance_m"),
    ("height min > max", {"height_range_m": [0.07, 0.03]}, "height_range_m"),
    ("diameter min > max", {"diameter_range_m": [0.06, 0.04]}, "diameter_range_m"),
    ("height not a pair", {"height_range_m": 0.05}, "height_range_m"),
    ("height beyond the bound", {"height_range_m": [0.03, 0.2]}, "height_range_m"),
    (
        "mesh step >= radius",
        {
            "radius_bound_m": 0.012,
            "clamp_distance_m": 0.012,
            "mesh_resolution_m": 0.015,
            "height_range_m": [0.01, 0.02],
            "diameter_range_m": [0.01, 0.02],
        },
        "mesh_resolution_m",
    ),
    ("mesh step out of range", {"mesh_resolution_m": 0.5}, "mesh_resolution_m"),
    ("unknown parameter", {"completer_defaults": {"warp_factor": 9}}, "warp_factor"),
    ("parameter type", {"completer_defaults": {"latent_weight": "lots"}}, "latent_weight"),
    ("parameter range", {"completer_defaults": {"max_iterations": 0}}, "max_iterations"),
    ("mesh step twice", {"completer_defaults": {"mesh_resolution_m": 0.001}}, "mesh_resolution_m"),
    ("unknown field", {"colour": "purple"}, "colour"),
    ("bad name", {"name": "Plum Tree"}, "name"),
    ("missing field", {"clamp_distance_m": _DROP}, "clamp_distance_m"),
    ("negative density", {"density_kg_m3": -1.0}, "density_kg_m3"),
    ("scale factors min > max", {"plausible_scale_factors": [1.2, 0.8]}, "plausible_scale_factors"),
    ("admissible not widening", {"admissible_scale_factors": [1.1, 1.3]}, "admissible_scale"),
    ("tilt", {"max_tilt_deg": 0}, "max_tilt_deg"),
    ("empty class name", {"segmenter_classes": [""]}, "segmenter_classes"),
]


@pytest.mark.parametrize(("case", "changes", "field"), BAD, ids=[case for case, _, _ in BAD])
def test_an_impossible_definition_is_rejected_naming_the_field(case, changes, field):
    with pytest.raises(InvalidArgumentError) as caught:
        parse_definition(_with(**changes), source="plum.yaml")
    assert caught.value.reason == "BAD_SPECIES_DEFINITION"
    assert field in caught.value.message and "plum.yaml" in caught.value.message
    assert field in caught.value.metadata["field"]


@pytest.mark.parametrize(
    "content", ["- just\n- a list\n", "name: [unclosed\n", "", "{}"], ids=str
)  # fmt: skip
def test_a_file_that_is_no_definition_is_rejected(tmp_path, content):
    path = tmp_path / "plum.yaml"
    path.write_text(content)
    with pytest.raises(InvalidArgumentError) as caught:
        read_definition(path)
    assert caught.value.reason == "BAD_SPECIES_DEFINITION" and str(path) in caught.value.message


def test_a_missing_definition_file_is_named(tmp_path):
    with pytest.raises(InvalidArgumentError, match="no such file") as caught:
        read_definition(tmp_path / "nothing.yaml")
    assert caught.value.reason == "BAD_SPECIES_DEFINITION"


# ---------------------------------------------------------------- the definition in a prior file


def _prior(definition=None, species="plum", radius=0.05, clamp=0.06) -> ShapePrior:
    torch.manual_seed(0)
    decoder = SdfDecoder(
        latent_size=4, hidden_width=8, hidden_layers=2, skip_layer=None,
        radius_bound_m=radius, clamp_distance_m=clamp,
    )  # fmt: skip
    return ShapePrior(
        species=species,
        decoder=decoder,
        latent_mean=np.zeros(4),
        latent_cov=np.eye(4),
        clamp_distance_m=clamp,
        radius_bound_m=radius,
        architecture=decoder.architecture,
        training={"shapes": 1, "source": "test"},
        definition=definition,
    )


def test_a_prior_file_carries_its_definition(tmp_path):
    plum = parse_definition(PLUM, source="test")
    path = _prior(plum).save(tmp_path / "plum.pt")
    payload = torch.load(path, weights_only=True)
    assert payload["species_definition"]["name"] == "plum"
    loaded = ShapePrior.load(path)
    assert loaded.definition == plum and definition_of(loaded) == plum


def test_an_older_prior_file_takes_the_shipped_definition(tmp_path):
    prior = _prior(species="strawberry", radius=0.04, clamp=0.05)
    path = prior.save(tmp_path / "strawberry.pt")
    assert "species_definition" not in torch.load(path, weights_only=True)
    assert ShapePrior.load(path).definition == species_info("strawberry")


def test_an_older_prior_file_of_an_unshipped_species_has_no_definition(tmp_path):
    loaded = ShapePrior.load(_prior().save(tmp_path / "plum.pt"))
    assert loaded.definition is None
    with pytest.raises(NotFoundError) as caught:
        definition_of(loaded)
    assert caught.value.reason == "UNKNOWN_SPECIES"


@pytest.mark.parametrize(
    ("key", "value"),
    [("species", "damson"), ("radius_bound_m", 0.06), ("clamp_distance_m", 0.07)],
)
def test_a_prior_file_whose_definition_disagrees_is_rejected(tmp_path, key, value):
    path = _prior(parse_definition(PLUM, source="test")).save(tmp_path / "plum.pt")
    payload = torch.load(path, weights_only=True)
    payload[key] = value
    torch.save(payload, path)
    with pytest.raises(InvalidArgumentError) as caught:
        ShapePrior.load(path)
    assert caught.value.reason == "PRIOR_SPECIES_MISMATCH" and key in caught.value.message


def test_saving_a_prior_with_another_species_definition_is_refused(tmp_path):
    strawberry = _prior(species_info("strawberry"), species="plum", radius=0.04, clamp=0.05)
    with pytest.raises(InvalidArgumentError) as caught:
        strawberry.save(tmp_path / "plum.pt")
    assert caught.value.reason == "PRIOR_SPECIES_MISMATCH"


def test_a_bad_definition_inside_a_prior_file_is_named(tmp_path):
    path = _prior(parse_definition(PLUM, source="test")).save(tmp_path / "plum.pt")
    payload = torch.load(path, weights_only=True)
    payload["species_definition"]["height_range_m"] = [0.07, 0.03]
    torch.save(payload, path)
    with pytest.raises(InvalidArgumentError) as caught:
        ShapePrior.load(path)
    assert caught.value.reason == "BAD_SPECIES_DEFINITION"
    assert "height_range_m" in caught.value.message and str(path) in caught.value.message


def test_a_request_for_another_species_than_the_file_fails(tmp_path):
    loaded = ShapePrior.load(_prior(parse_definition(PLUM, source="test")).save(tmp_path / "p.pt"))
    assert check_species(loaded, "plum", "p.pt") is loaded
    with pytest.raises(InvalidArgumentError) as caught:
        check_species(loaded, "sweet_pepper", "p.pt")
    assert caught.value.reason == "PRIOR_SPECIES_MISMATCH"


def test_training_with_another_species_definition_fails_before_any_work():
    from fruitmap.priors.train import train_prior

    with pytest.raises(InvalidArgumentError) as caught:
        train_prior("apple", [object()], source="test", definition=species_info("strawberry"))
    assert caught.value.reason == "PRIOR_SPECIES_MISMATCH"


# ---------------------------------------------------------------- CLI


def test_species_list_names_every_shipped_species(capsys):
    assert main(["species", "list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in SPECIES)
    assert main(["species", "list", "--json"]) == 0
    assert [d["name"] for d in json.loads(capsys.readouterr().out)] == list(SPECIES)


def test_species_show_prints_a_definition_that_reads_back(capsys, tmp_path):
    assert main(["species", "show", "sweet_pepper"]) == 0
    shown = yaml.safe_load(capsys.readouterr().out)
    assert parse_definition(shown, source="shown") == species_info("sweet_pepper")
    assert main(["species", "show", "strawberry", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["name"] == "strawberry"


def test_species_show_validates_a_file(capsys, tmp_path):
    good = tmp_path / "plum.yaml"
    good.write_text(yaml.safe_dump(PLUM))
    assert main(["species", "show", "--definition", str(good)]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["name"] == "plum"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(_with(radius_bound_m=-1)))
    assert main(["species", "show", "--definition", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "radius_bound_m" in err and "BAD_SPECIES_DEFINITION" in err
    assert main(["species", "show", "apple"]) == 1
    assert "UNKNOWN_SPECIES" in capsys.readouterr().err


# ---------------------------------------------------------------- segmenter classes


def test_segmenter_classes_map_to_their_species():
    assert species_for_class("sweet_pepper") == "sweet_pepper"
    assert species_for_class("capsicum") == "sweet_pepper"
    assert species_for_class("strawberry") == "strawberry"
    with pytest.raises(InvalidArgumentError) as caught:
        species_for_class("banana")
    assert caught.value.reason == "UNKNOWN_CLASS" and "capsicum" in caught.value.message


def test_the_mapper_reads_a_segmenter_class_as_its_species():
    instances = np.zeros((8, 8), np.uint16)
    instances[1:4, 1:4], instances[5:7, 5:7] = 1, 2
    frame = MapperFrame(
        index=0,
        timestamp_s=0.0,
        K=np.array([[100.0, 0.0, 4.0], [0.0, 100.0, 4.0], [0.0, 0.0, 1.0]]),
        T_world_camera=np.eye(4),
        depth_m=np.full((8, 8), 0.5, np.float32),
        instances=instances,
        instance_classes={1: "capsicum", 2: "strawberry"},
    )
    assert validate_frame(frame) == {1: "sweet_pepper", 2: "strawberry"}


def test_a_third_species_classes_join_the_table_and_the_first_claim_wins():
    plum = parse_definition(_with(segmenter_classes=["prunus", "pepper"]), source="test")
    table = species_by_class([*SPECIES.values(), plum])
    assert species_for_class("prunus", table) == "plum"
    assert species_for_class("plum", table) == "plum"
    assert species_for_class("pepper", table) == "sweet_pepper"  # shipped first: kept
