"""The shape priors a completer worker serves, loaded once at start-up."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from pathlib import Path

from fruitmap.errors import InvalidArgumentError, NotFoundError

_log = logging.getLogger(__name__)


class PriorStore:
    """Species name -> loaded ShapePrior; the shipped priors plus any extra prior files."""

    def __init__(self, priors: dict):
        self._priors = dict(priors)

    @classmethod
    def load(
        cls,
        extra_files: Iterable[str] = (),
        device: str = "cpu",
        priors_dir: str | Path = "",
        definitions: Iterable = (),
    ) -> PriorStore:
        """The shipped priors, then every *.pt of `priors_dir`, then `extra_files`; a later
        prior of a species replaces an earlier one (a user's prior beats the shipped one).
        `definitions` (SpeciesDefinitions, e.g. a mapper's --species-definition files) replace
        the definition of their species' prior: it must be that prior's (same radius bound and
        clamp distance, PRIOR_SPECIES_MISMATCH otherwise)."""
        from fruitmap.priors.prior import check_definition_matches, load_prior, shipped_priors

        priors = {}
        for name in shipped_priors():
            priors[name] = load_prior(name, device=device)
        for species, (prior, _) in (priors_in(priors_dir, device) if priors_dir else {}).items():
            priors[species] = prior
        for path in extra_files:
            prior = load_prior(path, device=device)
            priors[prior.species] = prior
        for definition in definitions:
            prior = priors.get(definition.name)
            if prior is not None:
                check_definition_matches(definition, prior, f"species {definition.name}")
                prior.definition = definition
        _log.info("priors loaded: %s", ", ".join(sorted(priors)) or "none")
        return cls(priors)

    def get(self, species: str):
        try:
            return self._priors[species]
        except KeyError:
            served = ", ".join(sorted(self._priors)) or "none"
            raise NotFoundError(
                f"no prior for species {species!r}; this worker serves: {served}",
                reason="UNKNOWN_SPECIES",
                metadata={"species": species, "served": served},
            ) from None

    def all(self) -> list:
        return [self._priors[name] for name in sorted(self._priors)]


def priors_in(folder: str | Path, device: str = "cpu") -> dict:
    """{species: (prior, file)} of the prior files of `folder`; two of one species are
    DUPLICATE_PRIOR (which of the two to serve would be a guess)."""
    from fruitmap.priors.prior import load_prior

    found: dict = {}
    for path in prior_files_in(folder):
        prior = load_prior(path, device=device)
        if prior.species in found:
            raise InvalidArgumentError(
                f"priors folder {path.parent}: {found[prior.species][1].name} and "
                f"{path.name} are both {prior.species} priors; keep one",
                reason="DUPLICATE_PRIOR",
                metadata={"species": prior.species},
            )
        found[prior.species] = (prior, path)
    return found


def prior_files_in(folder: str | Path) -> list[Path]:
    """The prior files (*.pt, sorted) of `folder`; NotFoundError when it is not a folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise NotFoundError(
            f"priors folder {folder}: no such folder", reason="PRIORS_DIR_NOT_FOUND"
        )
    files = sorted(folder.glob("*.pt"))
    if not files:
        _log.warning("priors folder %s holds no *.pt prior file", folder)
    return files
