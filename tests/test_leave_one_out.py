"""Leave-one-out over scans: every scan held out once, each augmentation trained and scored."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh
from completer_fixtures import TINY_ARCHITECTURE, tiny_training_config

from fruitmap.cli.main import main
from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.leave_one_out import (
    LeaveOneOutConfig,
    epochs_for,
    leave_one_out,
    summary_markdown,
)
from fruitmap.priors.prior import ShapePrior


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FRUITMAP_CACHE", str(tmp_path / "cache"))


def _ellipsoid(semi_axes) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.apply_scale(semi_axes)
    return mesh


SCANS = [
    _ellipsoid((0.015, 0.015, 0.02)),
    _ellipsoid((0.012, 0.013, 0.018)),
    _ellipsoid((0.018, 0.016, 0.014)),
]
NAMES = ["a.ply", "b.ply", "c.ply"]


def test_epochs_give_every_variant_the_same_number_of_steps():
    assert epochs_for(1500, 4, 6) == 1500  # one batch an epoch
    assert epochs_for(1500, 52, 6) == 167  # nine batches an epoch: 1503 steps
    assert epochs_for(1, 52, 6) == 1


@pytest.mark.numeric
def test_every_scan_is_held_out_once_with_each_augmentation(tmp_path):
    config = LeaveOneOutConfig(
        steps=60,
        augment=(0, 1),
        training=tiny_training_config(),
        architecture=TINY_ARCHITECTURE,
    )
    result = leave_one_out("plum_like", SCANS, NAMES, config, out_dir=tmp_path, progress=print)
    assert [fold["held_out"] for fold in result["folds"]] == NAMES
    for fold in result["folds"]:
        assert fold["held_out"] not in fold["trained_on"] and len(fold["trained_on"]) == 2
        plain, augmented = fold["variants"]
        assert (plain["augment"], plain["shapes"]) == (0, 2)
        assert (augmented["augment"], augmented["shapes"]) == (1, 4)
        for variant in fold["variants"]:
            assert set(variant["known_pose"]) == {"samples", "surface"}
            stem = Path(fold["held_out"]).stem
            path = tmp_path / f"plum_like-without-{stem}-augment{variant['augment']}.pt"
            prior = ShapePrior.load(path)
            assert prior.training["given_shapes"] == 2
            assert prior.training["shapes"] == variant["shapes"]
            # The fold's definition comes from its own training scans only.
            assert prior.definition.name == "plum_like"
    table = summary_markdown(result)
    assert table.count("| a.ply |") == 2 and "| **mean** | **1** |" in table
    json.dumps(result)  # the CLI writes it as JSON


def test_fewer_than_three_scans_are_refused():
    with pytest.raises(InvalidArgumentError) as error:
        leave_one_out("plum", SCANS[:2], NAMES[:2], LeaveOneOutConfig())
    assert error.value.reason == "TOO_FEW_SCANS"


def test_the_command_refuses_a_folder_with_too_few_scans(tmp_path, capsys):
    folder = tmp_path / "scans"
    folder.mkdir()
    for mesh, name in zip(SCANS[:2], NAMES[:2], strict=True):
        mesh.export(folder / name)
    code = main(
        ["prior", "loo", "--species", "plum", "--meshes", str(folder), "--out", str(tmp_path / "o")]
    )
    assert code != 0 and "TOO_FEW_SCANS" in capsys.readouterr().err


def test_negative_augmentation_is_refused():
    with pytest.raises(InvalidArgumentError) as error:
        leave_one_out("plum", SCANS, NAMES, LeaveOneOutConfig(augment=(0, -1)))
    assert error.value.reason == "BAD_ARG"
