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

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def _ellipsoids() -> list[trimesh.Trimesh]:
    meshes = []
    for radii in ((0.015, 0.015, 0.02), (0.012, 0.012, 0.018), (0.018, 0.016, 0.014)):
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        mesh.apply_scale(radii)
        meshes.append(mesh)
    return meshes


def _ellipsoid_probes(radii) -> tuple[torch.Tensor, torch.Tensor]:
    """200 points in the inner half of the ellipsoid, and 200 at 1.8 times its radii."""
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(200, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    inner = directions * radii * rng.uniform(0.0, 0.5, size=(200, 1))
    outer = directions * radii * 1.8
    return torch.tensor(inner, dtype=torch.float32), torch.tensor(outer, dtype=torch.float32)


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FRUITMAP_CACHE", str(tmp_path / "cache"))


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
    # A training run's path is chaotic (another machine's rounding takes another one): over
    # training seeds 0-9 the last losses were 0.14-0.47 of the first, so the bound is 0.7.
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:3]), losses
    assert prior.training["shapes"] == 3 and prior.training["epochs"] == 100
    assert prior.latent_mean.shape == (32,) and prior.latent_cov.shape == (32, 32)

    # The trained decoder describes the first ellipsoid: its inner half inside, the points at
    # 1.8 times its radii outside (every point, for every training seed of 0-9). The SDF at the
    # origin alone was as close to 0 as -0.0002 m for one seed.
    latent = torch.as_tensor(prior.training_latents[0])
    inner, outer = _ellipsoid_probes((0.015, 0.015, 0.02))
    assert (prior.decoder.sdf(inner, latent) < 0).float().mean() > 0.9
    assert (prior.decoder.sdf(outer, latent) > 0).float().mean() > 0.9
    points = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.038], [0.038, 0.0, 0.0]])
    sdf = prior.decoder.sdf(points, latent)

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
