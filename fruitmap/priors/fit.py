"""Latent-only fit of a prior to a shape at known pose (the prior's own evaluation).

Given object-frame points with known signed distances (surface points: 0), find the latent z
minimising  mean_i (D(x_i, z) - s_i)^2 + w (z - mu)^T Sigma^-1 (z - mu)  (the Mahalanobis prior of
the training codes) by Levenberg-Marquardt with the decoder's fused Jacobians d D / d z. The
damping adapts (a step is kept only if it lowers the cost), unlike the completer's fixed one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.prior import ShapePrior


@dataclass
class LatentFit:
    latent: np.ndarray
    cost: float
    iterations: int
    cost_history: list[float] = field(default_factory=list)


def fit_latent(
    prior: ShapePrior,
    points: np.ndarray,
    sdf: np.ndarray | None = None,
    *,
    iterations: int = 40,
    prior_weight: float = 1e-8,
    damping: float = 1e-3,
) -> LatentFit:
    """LM fit of the latent to `points` (N,3, object frame, metres) with SDF `sdf` (default 0).

    `prior_weight` scales the Mahalanobis term against the mean squared SDF residual (m^2).
    """
    import torch

    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise InvalidArgumentError(f"points must be (N,3), got {points.shape}", reason="BAD_POINTS")
    target = np.zeros(len(points)) if sdf is None else np.asarray(sdf, dtype=np.float64)
    if target.shape != (len(points),):
        raise InvalidArgumentError("sdf must have one value per point", reason="BAD_SDF")
    # Targets beyond the clamp cannot be reached by the tanh output.
    target = np.clip(target, -0.95 * prior.clamp_distance_m, 0.95 * prior.clamp_distance_m)
    decoder = prior.decoder
    parameter = next(decoder.parameters())
    dtype, device = parameter.dtype, parameter.device
    points_t = torch.as_tensor(points, dtype=dtype, device=device)
    mean = prior.latent_mean
    precision = np.linalg.inv(prior.latent_cov)
    n = len(points)

    def evaluate(z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        latent = torch.as_tensor(z, dtype=dtype, device=device)
        values, _, d_z = decoder.sdf_and_jacobians(points_t, latent)
        residual = values.double().cpu().numpy() - target
        delta = z - mean
        cost = float(residual @ residual / n + prior_weight * delta @ precision @ delta)
        return cost, residual, d_z.double().cpu().numpy()

    z = mean.copy()
    cost, residual, J = evaluate(z)
    history = [cost]
    lam = damping
    done = 0
    while done < iterations:
        done += 1
        H = J.T @ J / n + prior_weight * precision
        g = J.T @ residual / n + prior_weight * precision @ (z - mean)
        step = np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-12), -g)
        candidate = z + step
        new_cost, new_residual, new_J = evaluate(candidate)
        if new_cost < cost:
            converged = (cost - new_cost) < 1e-6 * cost
            z, cost, residual, J = candidate, new_cost, new_residual, new_J
            lam = max(lam / 3.0, 1e-7)
            history.append(cost)
            if converged:
                break
        else:
            lam *= 4.0
            if lam > 1e6:
                break
    return LatentFit(latent=z, cost=cost, iterations=done, cost_history=history)
