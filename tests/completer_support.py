"""Shared helpers of the completer tests: a small random-weight SDF MLP and synthetic views."""

from __future__ import annotations

import numpy as np
import torch

from fruitmap.completer.types import ViewObservation
from fruitmap.geometry.camera import pixel_directions


class SphereMlpDecoder(torch.nn.Module):
    """SDF = |x| - radius + amplitude * tanh(MLP([x, z])): a real MLP with random weights.

    The sphere gives the rendering a surface to see; the MLP makes every derivative (point and
    latent) non-trivial. Jacobians come from one backward pass, like the shipped decoders.
    """

    def __init__(self, latent_size: int = 8, hidden: int = 32, radius: float = 0.04, seed: int = 0):
        super().__init__()
        generator = torch.Generator().manual_seed(seed)
        self.radius = radius
        self.amplitude = 0.01
        self.latent_size = latent_size
        self.layers = torch.nn.ModuleList(
            [
                torch.nn.Linear(3 + latent_size, hidden),
                torch.nn.Linear(hidden, hidden),
                torch.nn.Linear(hidden, 1),
            ]
        )
        with torch.no_grad():
            for layer in self.layers:
                layer.weight.copy_(
                    torch.randn(layer.weight.shape, generator=generator)
                    * 1.5
                    / layer.weight.shape[1] ** 0.5
                )
                layer.bias.copy_(torch.randn(layer.bias.shape, generator=generator) * 0.1)

    def forward(self, points: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        h = torch.cat([points * 20.0, latent.expand(len(points), -1)], dim=1)
        for layer in self.layers[:-1]:
            h = torch.tanh(layer(h))
        return (
            points.norm(dim=1) - self.radius + self.amplitude * torch.tanh(self.layers[-1](h)[:, 0])
        )

    def sdf_and_jacobians(self, points: torch.Tensor, latent: torch.Tensor):
        points = points.detach().requires_grad_(True)
        latent_rows = latent.detach().expand(len(points), -1).clone().requires_grad_(True)
        h = torch.cat([points * 20.0, latent_rows], dim=1)
        for layer in self.layers[:-1]:
            h = torch.tanh(layer(h))
        sdf = (
            points.norm(dim=1) - self.radius + self.amplitude * torch.tanh(self.layers[-1](h)[:, 0])
        )
        grad_point, grad_latent = torch.autograd.grad(sdf.sum(), [points, latent_rows])
        return sdf.detach(), grad_point, grad_latent


def look_at_camera(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_world_camera of an OpenCV camera at `position` looking at `target` (world z up)."""
    z = target - position
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = position
    return T


def sphere_view(
    T_world_camera: np.ndarray, centre: np.ndarray, radius: float, size: int = 64, f: float = 180.0
) -> ViewObservation:
    """An analytic view of a sphere (depth and mask), for the Jacobian tests."""
    K = np.array([[f, 0.0, size / 2], [0.0, f, size / 2], [0.0, 0.0, 1.0]])
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    directions = pixel_directions(K, u, v)
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    c = R.T @ (centre - t)
    a = np.sum(directions**2, axis=-1)
    b = -2.0 * directions @ c
    disc = b * b - 4 * a * (c @ c - radius**2)
    hit = disc > 0
    depth = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0)
    return ViewObservation(
        K=K, T_world_camera=T_world_camera, depth_m=depth.astype(np.float32), mask=hit
    )
