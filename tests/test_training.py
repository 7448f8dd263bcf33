"""Auto-decoder training: a tiny run really reduces the loss, and its prior fits and meshes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.fit import fit_latent
from fruitmap.priors.meshing import mesh_from_latent
from fruitmap.priors.train import TrainingConfig, train_prior


def _ellipsoids() -> list[trimesh.Trimesh]:
    meshes = []
    for radii in ((0.015, 0.015, 0.02), (0.012, 0.012, 0.018), (0.018, 0.016, 0.014)):
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        mesh.apply_scale(radii)
        meshes.append(mesh)
    return meshes


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FRUITMAP_CACHE", str(tmp_path / "cache"))
    torch.set_num_threads(1)


def test_tiny_training_run_reduces_loss_and_gives_a_usable_prior(tmp_path):
    config = TrainingConfig(
        epochs=100,
        near_surface_samples=2000,
        uniform_samples=500,
        points_per_shape=1024,
        shapes_per_batch=3,
        lr_decoder=3e-3,
        lr_latent=1e-2,
        code_regularisation_ramp_epochs=10,
    )
    losses = []
    prior = train_prior(
        "strawberry",
        _ellipsoids(),
        source="test ellipsoids",
        config=config,
        architecture={"hidden_width": 32, "hidden_layers": 3},
        progress=False,
        on_epoch=lambda epoch, loss: losses.append(loss),
    )
    assert len(losses) == 100
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:3]), losses
    assert prior.training["shapes"] == 3 and prior.training["epochs"] == 100
    assert prior.latent_mean.shape == (32,) and prior.latent_cov.shape == (32, 32)

    # The trained decoder describes the first ellipsoid: origin inside, bound outside.
    latent = torch.as_tensor(prior.training_latents[0])
    points = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.038], [0.038, 0.0, 0.0]])
    sdf = prior.decoder.sdf(points, latent)
    assert sdf[0] < 0 < sdf[1] and sdf[2] > 0, sdf

    # And survives a round trip through the file.
    loaded = type(prior).load(prior.save(tmp_path / "tiny.pt"))
    torch.testing.assert_close(loaded.decoder.sdf(points, latent), sdf)

    # The latent fit to a training shape's surface brings it closer than the mean code.
    target = _ellipsoids()[0]
    surface = target.sample(500)
    fit = fit_latent(prior, surface, iterations=15)
    assert fit.cost_history[-1] < fit.cost_history[0]
    mesh = mesh_from_latent(prior, fit.latent, 0.002)
    assert mesh.is_watertight and mesh.volume > 0
    assert abs(mesh.extents[2] - 0.04) < 0.01


def test_training_rejects_empty_input():
    with pytest.raises(InvalidArgumentError):
        train_prior("strawberry", [], source="none", progress=False)
    with pytest.raises(InvalidArgumentError):
        train_prior(
            "strawberry",
            _ellipsoids(),
            source="x",
            config=TrainingConfig(epochs=0),
            progress=False,
        )
