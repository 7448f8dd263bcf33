"""DeepSDF auto-decoder training of a shape prior (Park et al., CVPR 2019, Sec. 4-5).

Every training shape gets its own latent code, initialised N(0, 0.01^2); Adam optimises the
decoder and the codes together on a clamped L1 loss plus DeepSDF's code regulariser. As in the
DeepSDF reference implementation, the regulariser is 1e-4 x the mean over the batch's samples of
the code norm ||z_i|| (not squared), ramped in linearly over the first epochs. The L1 loss is
measured in units of the radius bound R, so its scale (and that of the regulariser weight) is the
same for every species, like DeepSDF's unit-sphere normalisation.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.augmentation import AugmentationConfig, augment_shapes
from fruitmap.priors.prior import ShapePrior
from fruitmap.species import SPECIES
from fruitmap.species_definition import SpeciesDefinition

LOG = logging.getLogger(__name__)

DEFAULT_ARCHITECTURE = {"hidden_width": 128, "hidden_layers": 4, "skip_layer": None}


@dataclass
class TrainingConfig:
    """Hyper-parameters of one training run (defaults: the shipped priors' settings)."""

    epochs: int = 150
    # SDF samples cached per shape; each epoch draws `points_per_shape` of them per shape.
    near_surface_samples: int = 40_000
    uniform_samples: int = 10_000
    points_per_shape: int = 2048
    # Small batches: on 2 cores the number of optimiser steps, not the batch size, limits.
    shapes_per_batch: int = 6
    lr_decoder: float = 1e-3
    lr_latent: float = 5e-3
    # Learning rates fall by a cosine to this fraction of their start over the run.
    final_lr_fraction: float = 0.05
    code_regularisation: float = 1e-4
    code_regularisation_ramp_epochs: int = 30
    latent_init_std: float = 0.01
    seed: int = 0


def cache_dir() -> Path:
    """Where SDF samples are cached ($FRUITMAP_CACHE, else ~/.cache/fruitmap)."""
    return Path(os.environ.get("FRUITMAP_CACHE", Path.home() / ".cache" / "fruitmap")) / "sdf"


def cached_sdf_samples(
    mesh: trimesh.Trimesh, *, radius_m: float, n_surface: int, n_uniform: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """SDF samples of `mesh` (see fruitmap.priors.sdf_samples), cached by mesh content."""
    from fruitmap.priors.sdf_samples import sample_sdf

    digest = hashlib.sha1()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    digest.update(f"{radius_m}-{n_surface}-{n_uniform}-{seed}".encode())
    path = cache_dir() / f"{digest.hexdigest()}.npz"
    if path.is_file():
        with np.load(path) as data:
            return data["points"], data["sdf"]
    rng = np.random.default_rng(seed)
    points, sdf = sample_sdf(
        mesh, n_surface=n_surface, n_uniform=n_uniform, radius_m=radius_m, rng=rng
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez(tmp, points=points, sdf=sdf)
    tmp.replace(path)
    return points, sdf


def train_prior(
    species: str,
    meshes: Sequence[trimesh.Trimesh],
    *,
    source: str,
    config: TrainingConfig | None = None,
    architecture: dict | None = None,
    device: str = "cpu",
    progress: bool = True,
    on_epoch: Callable[[int, float], None] | None = None,
    radius_bound_m: float | None = None,
    clamp_distance_m: float | None = None,
    definition: SpeciesDefinition | None = None,
    augmentation: AugmentationConfig | None = None,
) -> ShapePrior:
    """Train a prior of `species` on `meshes` (object frame, metres, watertight).

    `augmentation` adds `per_shape` deformed and mixed shapes per mesh
    (fruitmap.priors.augmentation) within the definition's size ranges; it needs a definition.

    `source` describes the training set for the file's metadata (e.g. "procedural sweet_pepper
    seeds 0..119"). `on_epoch(epoch, mean_loss)` is called after every epoch. `definition` (the
    species' constants, stored in the prior file) defaults to the shipped one of `species`;
    `radius_bound_m` and `clamp_distance_m` override its values. Without a definition (a
    species fruitmap does not ship) both are needed, and the prior carries no definition.
    """
    import torch
    from tqdm import tqdm

    from fruitmap.priors.decoder import SdfDecoder
    from fruitmap.torch_device import checked_device

    checked_device(device)
    config = config or TrainingConfig()
    definition = _training_definition(species, definition, radius_bound_m, clamp_distance_m)
    if definition is not None:
        radius_bound_m, clamp_distance_m = definition.radius_bound_m, definition.clamp_distance_m
    if len(meshes) == 0:
        raise InvalidArgumentError("training needs at least one mesh", reason="NO_TRAINING_SHAPES")
    if config.epochs < 1 or config.points_per_shape < 1 or config.shapes_per_batch < 1:
        raise InvalidArgumentError(
            "epochs, points_per_shape and shapes_per_batch must be >= 1", reason="BAD_ARG"
        )
    started = time.perf_counter()
    radius_m, clamp_m = float(radius_bound_m), float(clamp_distance_m)
    given_shapes = len(meshes)
    if augmentation is not None and augmentation.per_shape > 0:
        if definition is None:
            raise InvalidArgumentError(
                "augmentation keeps shapes within a species definition's size ranges: give "
                "a definition",
                reason="BAD_ARG",
            )
        meshes = list(meshes) + augment_shapes(meshes, definition, augmentation)

    # 1. SDF samples per shape (cached), stacked into (S, M, 3) and (S, M).
    samples = [
        cached_sdf_samples(
            mesh,
            radius_m=radius_m,
            n_surface=config.near_surface_samples,
            n_uniform=config.uniform_samples,
            seed=config.seed + index,
        )
        for index, mesh in enumerate(
            tqdm(meshes, desc="SDF samples", unit="shape", disable=not progress)
        )
    ]
    points_all = torch.as_tensor(np.stack([p for p, _ in samples]), device=device)
    sdf_all = torch.as_tensor(np.stack([s for _, s in samples]), device=device)
    sdf_all = sdf_all.clamp(-clamp_m, clamp_m)
    n_shapes, n_samples = sdf_all.shape

    # 2. Decoder and per-shape codes, N(0, 0.01^2) as in DeepSDF.
    generator = torch.Generator(device="cpu").manual_seed(config.seed)
    torch.manual_seed(config.seed)
    arch = {**DEFAULT_ARCHITECTURE, **(architecture or {})}
    decoder = SdfDecoder(
        latent_size=32, radius_bound_m=radius_m, clamp_distance_m=clamp_m, **arch
    ).to(device)
    codes = torch.nn.Embedding(n_shapes, decoder.latent_size).to(device)
    with torch.no_grad():
        codes.weight.copy_(
            torch.randn(n_shapes, decoder.latent_size, generator=generator) * config.latent_init_std
        )
    optimiser = torch.optim.Adam(
        [
            {"params": decoder.parameters(), "lr": config.lr_decoder},
            {"params": codes.parameters(), "lr": config.lr_latent},
        ]
    )
    batches_per_epoch = -(-n_shapes // config.shapes_per_batch)
    base_lrs = [group["lr"] for group in optimiser.param_groups]

    # 3. Epochs: each shape once, `points_per_shape` random samples of it.
    history: list[float] = []
    bar = tqdm(range(config.epochs), desc=f"train {species}", unit="epoch", disable=not progress)
    step = 0
    total_steps = config.epochs * batches_per_epoch
    for epoch in bar:
        order = torch.randperm(n_shapes, generator=generator).to(device)
        epoch_loss = 0.0
        ramp = min(1.0, (epoch + 1) / max(1, config.code_regularisation_ramp_epochs))
        for start in range(0, n_shapes, config.shapes_per_batch):
            shapes = order[start : start + config.shapes_per_batch]
            pick = torch.randint(
                n_samples, (len(shapes), config.points_per_shape), generator=generator
            ).to(device)
            points = points_all[shapes[:, None], pick].reshape(-1, 3)
            target = sdf_all[shapes[:, None], pick].reshape(-1)
            latents = codes(shapes).repeat_interleave(config.points_per_shape, dim=0)
            predicted = decoder(points, latents)
            # Output is already within ± clamp (tanh), the target clamped above: clamped L1.
            l1 = (predicted - target).abs().mean() / radius_m
            regulariser = config.code_regularisation * ramp * latents.norm(dim=1).mean()
            loss = l1 + regulariser
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            step += 1
            # Cosine decay from the start rate to final_lr_fraction of it.
            fraction = config.final_lr_fraction + (1 - config.final_lr_fraction) * 0.5 * (
                1 + np.cos(np.pi * step / total_steps)
            )
            for group, lr in zip(optimiser.param_groups, base_lrs, strict=True):
                group["lr"] = lr * fraction
            epoch_loss += float(l1.detach()) * len(shapes)
        epoch_loss /= n_shapes
        history.append(epoch_loss)
        bar.set_postfix(l1_mm=f"{epoch_loss * radius_m * 1000:.3f}")
        if on_epoch is not None:
            on_epoch(epoch, epoch_loss)

    # 4. The prior: weights, code statistics, and what it was trained on.
    decoder.eval()
    latents = codes.weight.detach().cpu().double().numpy()
    mean = latents.mean(axis=0)
    cov = np.cov(latents, rowvar=False) if n_shapes > 1 else np.zeros((32, 32))
    cov = np.atleast_2d(cov) + 1e-8 * np.eye(decoder.latent_size)
    training = {
        "shapes": n_shapes,
        "given_shapes": given_shapes,
        "augmentation": None if augmentation is None else augmentation.to_json(),
        "source": source,
        "samples_per_shape": int(n_samples),
        "epochs": config.epochs,
        "final_loss": history[-1],
        "final_l1_mm": history[-1] * radius_m * 1000,
        "loss_history": [float(v) for v in history],
        "seed": config.seed,
        "duration_s": time.perf_counter() - started,
        "device": device,
        "torch_threads": torch.get_num_threads(),
        "config": asdict(config),
    }
    return ShapePrior(
        species=species,
        decoder=decoder.cpu(),
        latent_mean=mean,
        latent_cov=cov,
        clamp_distance_m=clamp_m,
        radius_bound_m=radius_m,
        architecture=decoder.architecture,
        training=training,
        training_latents=latents.astype(np.float32),
        definition=definition,
    )


def _training_definition(
    species: str,
    definition: SpeciesDefinition | None,
    radius_bound_m: float | None,
    clamp_distance_m: float | None,
) -> SpeciesDefinition | None:
    """The definition the prior is trained with and carries: `definition` or the shipped one,
    with the given radius bound and clamp distance (validated again); None when the species
    has neither and both values are given."""
    from fruitmap.species import species_info

    if definition is None:
        if species not in SPECIES and radius_bound_m and clamp_distance_m:
            return None
        definition = species_info(species)  # NotFoundError names the known species
    elif definition.name != species:
        raise InvalidArgumentError(
            f"the species definition is of {definition.name!r}, the prior is of {species!r}",
            reason="PRIOR_SPECIES_MISMATCH",
        )
    overrides = {"radius_bound_m": radius_bound_m, "clamp_distance_m": clamp_distance_m}
    overrides = {k: float(v) for k, v in overrides.items() if v}
    return definition.with_values(**overrides) if overrides else definition
