"""The spread of the equatorial diameter over the fits that explain the data about equally well.

A completion that restarts (pipeline._restart, decision 012) ends with several full joint fits
of the same problem from different rotations. Those whose final cost is within
COST_TOLERANCE of the kept fit's (and that are plausible, as the kept one is) fit the points
and views about equally well: the data cannot tell them apart, so the spread of their
equatorial diameters is a lower bound on how uncertain the kept diameter is. A completion with
a single fit has no such evidence and reports no range (None), never a guessed one.

The kept fit (and the first fit, if another was kept) already has a mesh at the species'
resolution. The others are meshed on a grid COARSE_FACTOR times coarser (about a quarter of the
decoder queries), and their diameters shifted by the kept fit's fine-minus-coarse difference so
that the grid's own bias does not widen the range.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from fruitmap.completer import plausibility
from fruitmap.errors import FittingError
from fruitmap.geometry.fruit_size import DiameterRange

# Fits whose cost is at most (1 + COST_TOLERANCE) x the kept fit's count as explaining the data
# equally well: 10 % more cost is about 5 % larger residuals (sqrt(1.1) = 1.049), less than the
# variation of the cost between two ray samplings of the same fit.
COST_TOLERANCE = 0.10
# The alternatives' meshes are this many times coarser than the species' mesh resolution.
COARSE_FACTOR = 2


@dataclass
class RestartFits:
    """The full fits of a restarted completion: `fits[kept]` is the result, `fits[0]` the
    first fit; `fine_diameters_m` holds the diameters already measured on full meshes."""

    fits: list  # lm.LmResult
    kept: int
    fine_diameters_m: dict[int, float]


def consistent_fits(fits: list, kept: int, bounds: plausibility.PlausibilityBounds) -> list[int]:
    """Indices of the fits within COST_TOLERANCE of the kept fit's cost, among the plausible
    ones (among all where none is plausible, as the restart's choice does); `kept` first."""
    plausible = [
        i for i, fit in enumerate(fits) if not plausibility.check(fit.state.T_world_object, bounds)
    ]
    pool = plausible if kept in plausible else range(len(fits))
    limit = fits[kept].cost * (1.0 + COST_TOLERANCE)
    return [kept] + [i for i in pool if i != kept and fits[i].cost <= limit]


def diameter_range(
    restarts: RestartFits | None,
    bounds: plausibility.PlausibilityBounds,
    coarse_diameter_m: Callable[[object], float],
) -> DiameterRange | None:
    """The range of the equatorial diameters of the consistent fits (None without restarts).

    `coarse_diameter_m(state)` meshes a fit state on the coarse grid and returns its diameter;
    a FittingError from it (a latent without a surface) leaves that fit out.
    """
    if restarts is None or len(restarts.fits) < 2:
        return None
    kept, fine = restarts.kept, restarts.fine_diameters_m
    diameters = [fine[kept]]
    bias_m = None  # fine - coarse diameter of the kept fit, measured once when first needed
    for i in consistent_fits(restarts.fits, kept, bounds)[1:]:
        if i in fine:
            diameters.append(fine[i])
            continue
        try:
            if bias_m is None:
                bias_m = fine[kept] - coarse_diameter_m(restarts.fits[kept].state)
            diameters.append(coarse_diameter_m(restarts.fits[i].state) + bias_m)
        except FittingError:
            continue
    return DiameterRange(min(diameters), max(diameters), len(diameters))
