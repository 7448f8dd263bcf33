"""Prior file: save/load round trip, bad files rejected with typed errors, shipped priors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fruitmap.errors import InvalidArgumentError, NotFoundError
from fruitmap.priors.decoder import SdfDecoder
from fruitmap.priors.prior import ShapePrior, load_prior, shipped_priors

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def _prior() -> ShapePrior:
    torch.manual_seed(0)
    decoder = SdfDecoder(
        latent_size=4,
        hidden_width=16,
        hidden_layers=3,
        skip_layer=1,
        radius_bound_m=0.04,
        clamp_distance_m=0.05,
    )
    latents = np.random.default_rng(0).normal(size=(10, 4)).astype(np.float32)
    return ShapePrior(
        species="strawberry",
        decoder=decoder,
        latent_mean=latents.mean(0).astype(np.float64),
        latent_cov=np.cov(latents.T).astype(np.float64),
        clamp_distance_m=0.05,
        radius_bound_m=0.04,
        architecture=decoder.architecture,
        training={"shapes": 10, "source": "test", "seed": 0},
        training_latents=latents,
    )


def test_save_load_round_trip_gives_identical_outputs(tmp_path):
    prior = _prior()
    path = prior.save(tmp_path / "sub" / "p.pt")
    loaded = ShapePrior.load(path)
    assert loaded.species == "strawberry" and loaded.latent_size == 4
    assert loaded.architecture == prior.architecture and loaded.training == prior.training
    np.testing.assert_array_equal(loaded.latent_mean, prior.latent_mean)
    np.testing.assert_array_equal(loaded.latent_cov, prior.latent_cov)
    np.testing.assert_array_equal(loaded.training_latents, prior.training_latents)
    points = torch.rand(100, 3) * 0.05
    latent = torch.randn(4)
    with torch.no_grad():
        torch.testing.assert_close(
            loaded.decoder(points, latent), prior.decoder(points, latent), atol=0, rtol=0
        )
    assert load_prior(str(path)).species == "strawberry"


def _write(path, payload):
    torch.save(payload, path)
    return path


def test_bad_files_are_rejected_naming_the_file(tmp_path):
    good = tmp_path / "good.pt"
    _prior().save(good)
    payload = torch.load(good, weights_only=True)

    not_torch = tmp_path / "junk.pt"
    not_torch.write_bytes(b"not a torch file")
    with pytest.raises(InvalidArgumentError, match=r"junk\.pt"):
        ShapePrior.load(not_torch)

    with pytest.raises(InvalidArgumentError, match=r"other\.pt"):
        ShapePrior.load(_write(tmp_path / "other.pt", {"weights": torch.zeros(3)}))

    future = {**payload, "format_version": 99}
    with pytest.raises(InvalidArgumentError, match="version 99") as info:
        ShapePrior.load(_write(tmp_path / "future.pt", future))
    assert info.value.reason == "UNSUPPORTED_PRIOR_VERSION"

    lacking = {k: v for k, v in payload.items() if k != "latent_cov"}
    with pytest.raises(InvalidArgumentError, match="latent_cov"):
        ShapePrior.load(_write(tmp_path / "lacking.pt", lacking))

    wrong_arch = {**payload, "architecture": {**payload["architecture"], "hidden_width": 8}}
    with pytest.raises(InvalidArgumentError, match=r"wrong_arch\.pt"):
        ShapePrior.load(_write(tmp_path / "wrong_arch.pt", wrong_arch))


def test_unknown_prior_lists_shipped_names(tmp_path):
    with pytest.raises(NotFoundError) as info:
        load_prior("banana_nonexistent")
    assert info.value.reason == "UNKNOWN_PRIOR"
    for name in shipped_priors():
        assert name in info.value.message


@pytest.mark.parametrize("species", ["sweet_pepper", "strawberry"])
def test_shipped_priors_are_small_and_give_plausible_sdf(species):
    from fruitmap.species import species_info

    path = shipped_priors()[species]
    assert path.stat().st_size < 2 * 1024 * 1024
    prior = load_prior(species)
    assert prior.species == species and prior.latent_size == 32
    info = species_info(species)
    assert prior.radius_bound_m == info.radius_bound_m
    assert prior.clamp_distance_m == info.clamp_distance_m
    latent = torch.as_tensor(prior.latent_mean, dtype=torch.float32)
    far = torch.tensor([[0.0, 0.0, 0.95], [0.95, 0.0, 0.0]]) * prior.radius_bound_m
    points = torch.cat([torch.zeros(1, 3), far])
    sdf, _, _ = prior.decoder.sdf_and_jacobians(points, latent)
    assert sdf[0] < 0, "the origin lies inside a typical fruit"
    assert (sdf[1:] > 0).all(), "the edge of the bounding sphere lies outside"


def test_prior_list_command_shows_shipped_priors(capsys):
    import json

    from fruitmap.cli.main import main

    assert main(["prior", "list", "--json"]) == 0
    rows = {row["name"]: row for row in json.loads(capsys.readouterr().out)}
    assert set(shipped_priors()) <= set(rows)
    for row in rows.values():
        assert row["training"]["shapes"] >= 100 and row["latent_size"] == 32


def test_prior_eval_command_rejects_unknown_prior(capsys):
    from fruitmap.cli.main import main

    assert main(["prior", "eval", "no_such_prior", "--count", "1"]) == 1
    assert "UNKNOWN_PRIOR" in capsys.readouterr().err


def test_prior_eval_command_fits_a_held_out_strawberry(tmp_path, capsys):
    import json

    from fruitmap.cli.main import main

    out = tmp_path / "eval.json"
    args = ["prior", "eval", "strawberry", "--count", "1", "--surface-only", "--json", str(out)]
    assert main(args) == 0
    result = json.loads(out.read_text())
    assert result["count"] == 1 and result["seeds"] == "1000000..1000000"
    assert result["mean"]["chamfer_mm"] < 1.0 and result["mean"]["fscore"] > 0.97
    assert "chamfer (mm)" in capsys.readouterr().out


def test_prior_eval_command_scales_scans(tmp_path):
    import json
    from pathlib import Path

    from fruitmap.cli.main import main

    scans = Path(__file__).resolve().parents[1] / "data" / "scans"
    out = tmp_path / "eval.json"
    args = ["prior", "eval", "strawberry", "--meshes", str(scans)]
    args += ["--include", "*plum*", "--mesh-scale", "0.5", "--surface-only", "--threads", "1"]
    assert main([*args, "--json", str(out)]) == 0
    half = json.loads(out.read_text())
    assert half["count"] == 1 and "scaled by 0.5" in half["what"]
    # The YCB plum is 53-57 mm across; halved it is strawberry-sized.
    assert 25.0 < half["shapes"][0]["true_diameter_mm"] < 30.0


@pytest.mark.parametrize("extra", [["--mesh-scale", "0"], ["--count", "1", "--mesh-scale", "2"]])
def test_prior_eval_command_rejects_a_bad_mesh_scale(extra, capsys):
    from fruitmap.cli.main import main

    assert main(["prior", "eval", "strawberry", *extra]) == 1
    assert "BAD_ARG" in capsys.readouterr().err
