"""A trained shape prior: the decoder plus everything needed to use it, in one versioned file.

File format (version 1): `torch.save` of a plain dict holding only tensors, strings, numbers,
lists, dicts and None, so that `torch.load(weights_only=True)` can read it without running code:

    format            "fruitmap-shape-prior"
    format_version    1
    species           str
    architecture      dict, SdfDecoder keyword arguments (sizes, radius bound, clamp distance)
    state_dict        {name: float32 tensor}, the decoder weights
    latent_mean       (C,) float64 tensor, mean of the training shapes' latents
    latent_cov        (C,C) float64 tensor, their covariance
    training_latents  (S,C) float32 tensor, the training shapes' latents (may be empty)
    clamp_distance_m  float
    radius_bound_m    float
    training          dict: shapes, source, samples_per_shape, epochs, final_loss, seed,
                      duration_s, ...
    species_definition  optional dict, the species definition the prior was trained with
                      (fruitmap.species_definition; its `name` is `species`, its radius bound
                      and clamp distance the file's). Files without one (older ones) take the
                      shipped definition of `species`, if there is one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fruitmap.errors import InvalidArgumentError, NotFoundError
from fruitmap.species_definition import SpeciesDefinition, parse_definition

FORMAT_NAME = "fruitmap-shape-prior"
FORMAT_VERSION = 1
SUPPORTED_VERSIONS = (1,)
_REQUIRED_KEYS = (
    "format",
    "format_version",
    "species",
    "architecture",
    "state_dict",
    "latent_mean",
    "latent_cov",
    "clamp_distance_m",
    "radius_bound_m",
    "training",
)
SHIPPED_DIR = Path(__file__).resolve().parent / "data"


@dataclass
class ShapePrior:
    """A DeepSDF shape prior of one species (see the module docstring for the file format)."""

    species: str
    decoder: Any  # fruitmap.priors.decoder.SdfDecoder (torch imported lazily)
    latent_mean: np.ndarray
    latent_cov: np.ndarray
    clamp_distance_m: float
    radius_bound_m: float
    architecture: dict
    training: dict = field(default_factory=dict)
    format_version: int = FORMAT_VERSION
    training_latents: np.ndarray | None = None
    # The species' constants; None for a file of a species with neither an embedded nor a
    # shipped definition (see definition_of).
    definition: SpeciesDefinition | None = None

    @property
    def latent_size(self) -> int:
        return int(self.architecture["latent_size"])

    def save(self, path: str | Path) -> Path:
        """Write the prior to `path` (parent folders are created); returns the path."""
        import torch

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        latents = self.training_latents
        payload = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "species": self.species,
            "architecture": dict(self.architecture),
            "state_dict": {
                k: v.detach().to("cpu", torch.float32).clone()
                for k, v in self.decoder.state_dict().items()
            },
            "latent_mean": torch.as_tensor(np.asarray(self.latent_mean, dtype=np.float64)),
            "latent_cov": torch.as_tensor(np.asarray(self.latent_cov, dtype=np.float64)),
            "training_latents": torch.as_tensor(
                np.zeros((0, self.latent_size), np.float32)
                if latents is None
                else np.asarray(latents, dtype=np.float32)
            ),
            "clamp_distance_m": float(self.clamp_distance_m),
            "radius_bound_m": float(self.radius_bound_m),
            "training": dict(self.training),
        }
        if self.definition is not None:
            check_definition_matches(self.definition, self, str(path))
            payload["species_definition"] = self.definition.document()
        torch.save(payload, path)
        return path

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> ShapePrior:
        """Read a prior file; InvalidArgumentError naming the file if it is not a valid one."""
        import torch

        from fruitmap.priors.decoder import build_decoder
        from fruitmap.torch_device import checked_device

        checked_device(device)
        path = Path(path)
        if not path.is_file():
            raise NotFoundError(f"prior file {path} does not exist", reason="UNKNOWN_PRIOR")
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as error:
            raise InvalidArgumentError(
                f"{path} is not a readable fruitmap prior file: {error}", reason="BAD_PRIOR_FILE"
            ) from None
        if not isinstance(payload, dict) or payload.get("format") != FORMAT_NAME:
            raise InvalidArgumentError(
                f"{path} is not a fruitmap prior file (no format tag {FORMAT_NAME!r})",
                reason="BAD_PRIOR_FILE",
            )
        version = payload.get("format_version")
        if version not in SUPPORTED_VERSIONS:
            raise InvalidArgumentError(
                f"{path}: prior format version {version!r} is not supported "
                f"(this fruitmap reads {list(SUPPORTED_VERSIONS)})",
                reason="UNSUPPORTED_PRIOR_VERSION",
            )
        missing = [key for key in _REQUIRED_KEYS if key not in payload]
        if missing:
            raise InvalidArgumentError(
                f"{path}: prior file lacks keys {missing}", reason="BAD_PRIOR_FILE"
            )
        try:
            decoder = build_decoder(payload["architecture"])
            decoder.load_state_dict(payload["state_dict"])
        except (RuntimeError, InvalidArgumentError, TypeError) as error:
            raise InvalidArgumentError(
                f"{path}: decoder weights do not match the architecture: {error}",
                reason="BAD_PRIOR_FILE",
            ) from None
        decoder.to(device).eval()
        for parameter in decoder.parameters():
            parameter.requires_grad_(False)
        latent_mean = payload["latent_mean"].double().numpy()
        latent_cov = payload["latent_cov"].double().numpy()
        C = decoder.latent_size
        if latent_mean.shape != (C,) or latent_cov.shape != (C, C):
            raise InvalidArgumentError(
                f"{path}: latent mean/covariance shapes {latent_mean.shape}, {latent_cov.shape} "
                f"do not match latent size {C}",
                reason="BAD_PRIOR_FILE",
            )
        latents = payload.get("training_latents")
        definition = _definition_in(payload, path)
        return cls(
            species=str(payload["species"]),
            decoder=decoder,
            latent_mean=latent_mean,
            latent_cov=latent_cov,
            clamp_distance_m=float(payload["clamp_distance_m"]),
            radius_bound_m=float(payload["radius_bound_m"]),
            architecture=dict(payload["architecture"]),
            training=dict(payload["training"]),
            format_version=int(version),
            training_latents=None if latents is None else latents.float().numpy(),
            definition=definition,
        )


def _definition_in(payload: dict, path: Path) -> SpeciesDefinition | None:
    """The file's own species definition, else the shipped one of its species (or None)."""
    from fruitmap.species import SPECIES

    species = str(payload["species"])
    embedded = payload.get("species_definition")
    if embedded is None:
        return SPECIES.get(species)
    definition = parse_definition(embedded, source=f"prior file {path}")
    check_definition_matches(definition, payload, str(path))
    return definition


def check_definition_matches(definition: SpeciesDefinition, prior, where: str) -> None:
    """PRIOR_SPECIES_MISMATCH unless `definition` is the one of `prior` (a ShapePrior or a
    prior file's payload): the same species, radius bound and clamp distance."""
    get = prior.get if isinstance(prior, dict) else lambda key: getattr(prior, key)
    checks = (
        ("species", definition.name, str(get("species"))),
        ("radius_bound_m", definition.radius_bound_m, float(get("radius_bound_m"))),
        ("clamp_distance_m", definition.clamp_distance_m, float(get("clamp_distance_m"))),
    )
    for name, in_definition, in_prior in checks:
        if in_definition != in_prior:
            raise InvalidArgumentError(
                f"{where}: the species definition says {name} {in_definition!r}, the prior "
                f"{in_prior!r}",
                reason="PRIOR_SPECIES_MISMATCH",
                metadata={"field": name},
            )


def definition_of(prior) -> SpeciesDefinition:
    """The species definition a completion with `prior` uses: the prior's own, else the
    shipped one of its species (NotFoundError UNKNOWN_SPECIES when there is none)."""
    from fruitmap.species import species_info

    definition = getattr(prior, "definition", None)
    return definition if definition is not None else species_info(prior.species)


def check_species(prior: ShapePrior, species: str, where: str) -> ShapePrior:
    """`prior`, or PRIOR_SPECIES_MISMATCH when it is not a prior of `species`."""
    if prior.species != species:
        raise InvalidArgumentError(
            f"{where} is a {prior.species} prior, not a {species} one",
            reason="PRIOR_SPECIES_MISMATCH",
            metadata={"prior_species": prior.species, "requested_species": species},
        )
    return prior


def shipped_priors() -> dict[str, Path]:
    """{species: file} of the priors shipped inside the package (fruitmap/priors/data/*.pt)."""
    return {path.stem: path for path in sorted(SHIPPED_DIR.glob("*.pt"))}


def load_prior(name_or_path: str | Path, device: str = "cpu") -> ShapePrior:
    """A shipped prior by species name, or a prior file by path.

    NotFoundError (reason UNKNOWN_PRIOR) lists the shipped names when neither matches.
    """
    shipped = shipped_priors()
    if str(name_or_path) in shipped:
        return ShapePrior.load(shipped[str(name_or_path)], device=device)
    path = Path(name_or_path)
    if path.is_file():
        return ShapePrior.load(path, device=device)
    names = ", ".join(shipped) or "none"
    raise NotFoundError(
        f"no shipped prior or prior file named {str(name_or_path)!r}; shipped priors: {names}",
        reason="UNKNOWN_PRIOR",
        metadata={"shipped": names},
    )
