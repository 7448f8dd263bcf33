"""The shape priors a completer worker serves, loaded once at start-up."""

from __future__ import annotations

import logging

from fruitmap.errors import NotFoundError

_log = logging.getLogger(__name__)


class PriorStore:
    """Species name -> loaded ShapePrior; the shipped priors plus any extra prior files."""

    def __init__(self, priors: dict):
        self._priors = dict(priors)

    @classmethod
    def load(cls, extra_files: list[str] = (), device: str = "cpu") -> PriorStore:
        from fruitmap.priors.prior import load_prior, shipped_priors

        priors = {}
        for name in shipped_priors():
            priors[name] = load_prior(name, device=device)
        for path in extra_files:
            prior = load_prior(path, device=device)
            priors[prior.species] = prior  # a user's prior replaces the shipped one
        _log.info("priors loaded: %s", ", ".join(sorted(priors)) or "none")
        return cls(priors)

    def get(self, species: str):
        try:
            return self._priors[species]
        except KeyError:
            known = ", ".join(sorted(self._priors)) or "none"
            raise NotFoundError(
                f"no prior for species {species!r}; this worker has: {known}",
                reason="UNKNOWN_SPECIES",
                metadata={"species": species},
            ) from None

    def all(self) -> list:
        return [self._priors[name] for name in sorted(self._priors)]
