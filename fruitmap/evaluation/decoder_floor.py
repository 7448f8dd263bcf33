"""The completer's cost floor: its decoder work at the decoder's large-batch rate.

`decoder_rates(prior)` times the prior's decoder on one large batch (20 000 points in its
radius bound, one latent, median of several runs), forward-only and with Jacobians, as the
completer calls it (fruitmap.completer.decoding.BoundSdf). A completion that decoded F points
forward and J with Jacobians (CompletionResult.decoder_work) cannot take less than
F x forward rate + J x Jacobian rate on this host; `fruitmap bench completer` reports its time
against that floor, measured in the same run.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class DecoderRates:
    forward_us_per_point: float
    jacobian_us_per_point: float
    batch: int

    def floor_s(self, work) -> float:
        """Seconds of `work` (a DecoderWork) at these rates."""
        return 1e-6 * (
            work.forward_points * self.forward_us_per_point
            + work.jacobian_points * self.jacobian_us_per_point
        )

    def to_json(self) -> dict:
        return asdict(self)


def decoder_rates(prior, *, batch: int = 20_000, repeats: int = 7, seed: int = 0) -> DecoderRates:
    """Median large-batch microseconds per point of `prior`'s decoder, both paths."""
    from fruitmap.completer.decoding import BoundSdf
    from fruitmap.priors.sdf_samples import sample_in_sphere

    rng = np.random.default_rng(seed)
    points = sample_in_sphere(batch, prior.radius_bound_m, rng).astype(np.float64)
    bound = BoundSdf(prior.decoder, prior.latent_mean)
    bound.values(points[:100])  # warm-up: lazy set-up, thread pool
    bound.samples(points[:100])
    forward, jacobian = [], []
    for _ in range(repeats):
        started = time.perf_counter()
        bound.values(points)
        forward.append(time.perf_counter() - started)
        started = time.perf_counter()
        bound.samples(points)
        jacobian.append(time.perf_counter() - started)
    return DecoderRates(
        forward_us_per_point=1e6 * float(np.median(forward)) / batch,
        jacobian_us_per_point=1e6 * float(np.median(jacobian)) / batch,
        batch=batch,
    )


def combined(first: DecoderRates, second: DecoderRates) -> DecoderRates:
    """The mean of two measurements (before and after a run's cases)."""
    return DecoderRates(
        0.5 * (first.forward_us_per_point + second.forward_us_per_point),
        0.5 * (first.jacobian_us_per_point + second.jacobian_us_per_point),
        first.batch,
    )
