"""One batched call of the shape prior's decoder: SDF values and their per-point Jacobians.

The decoder's `sdf_and_jacobians(points (N,3), latent (C,))` returns the SDF and its
derivatives w.r.t. each point and the latent in one backward pass (rows are independent, so a
single vector-Jacobian product gives every per-point gradient). This module only moves arrays
between numpy (float64, the solver's bookkeeping) and the decoder's torch dtype and device.

`BoundSdf` prepares a decoder for one latent once (SdfDecoder.bind): the ray tracing of one
evaluation makes ~15 small decoder calls, where the per-call set-up was a measurable share.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from fruitmap.completer.decoder_work import record_forward, record_jacobian


class SdfDecoder(Protocol):
    def sdf_and_jacobians(self, points: Any, latent: Any) -> tuple[Any, Any, Any]: ...


@dataclass
class SdfSamples:
    """SDF values (N,) in object units and their gradients w.r.t. point (N,3) and latent (N,C)."""

    sdf: np.ndarray
    grad_point: np.ndarray
    grad_latent: np.ndarray


def _decoder_tensor_kind(decoder: Any) -> tuple[Any, Any]:
    import torch

    tensor = next(iter(decoder.parameters()), None)
    if tensor is None:
        return torch.float32, torch.device("cpu")
    return tensor.dtype, tensor.device


def _to_numpy(value: Any) -> np.ndarray:
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=np.float64)


def evaluate_sdf(decoder: Any, points_object: np.ndarray, latent: np.ndarray) -> SdfSamples:
    """SDF and Jacobians of `decoder` at object-frame points for one latent code."""
    latent = np.asarray(latent, dtype=np.float64)
    n = len(points_object)
    if n == 0:
        return SdfSamples(np.zeros(0), np.zeros((0, 3)), np.zeros((0, latent.shape[0])))
    if hasattr(decoder, "parameters"):
        import torch

        dtype, device = _decoder_tensor_kind(decoder)
        points_t = torch.as_tensor(np.asarray(points_object), dtype=dtype, device=device)
        latent_t = torch.as_tensor(latent, dtype=dtype, device=device)
        sdf, grad_point, grad_latent = decoder.sdf_and_jacobians(points_t, latent_t)
    else:
        sdf, grad_point, grad_latent = decoder.sdf_and_jacobians(points_object, latent)
    record_jacobian(n)
    return _samples(n, sdf, grad_point, grad_latent)


def _samples(n: int, sdf: Any, grad_point: Any, grad_latent: Any) -> SdfSamples:
    return SdfSamples(
        _to_numpy(sdf).reshape(n), _to_numpy(grad_point).reshape(n, 3), _to_numpy(grad_latent)
    )


def evaluate_sdf_values(decoder: Any, points_object: np.ndarray, latent: np.ndarray) -> np.ndarray:
    """SDF values only (N,): the decoder's fast forward path when it has one."""
    n = len(points_object)
    if n == 0:
        return np.zeros(0)
    if hasattr(decoder, "sdf") and hasattr(decoder, "parameters"):
        import torch

        dtype, device = _decoder_tensor_kind(decoder)
        points_t = torch.as_tensor(np.asarray(points_object), dtype=dtype, device=device)
        latent_t = torch.as_tensor(np.asarray(latent), dtype=dtype, device=device)
        record_forward(n)
        return _to_numpy(decoder.sdf(points_t, latent_t)).reshape(n)
    return evaluate_sdf(decoder, points_object, latent).sdf


class BoundSdf:
    """The decoder prepared for many calls with one latent: `values(points)` and
    `samples(points)`, numpy in, numpy out."""

    def __init__(self, decoder: Any, latent: np.ndarray):
        self._decoder = decoder
        self._latent = np.asarray(latent, dtype=np.float64)
        self._bound = None
        # Only a decoder CLASS with `bind` (SdfDecoder) is bound; wrappers that forward
        # attributes (test doubles) keep their own per-call methods.
        if callable(getattr(type(decoder), "bind", None)):
            import torch

            dtype, self._device = _decoder_tensor_kind(decoder)
            self._dtype = dtype
            latent = torch.as_tensor(self._latent, dtype=dtype, device=self._device)
            self._bound = decoder.bind(latent)
            self._torch = torch

    def _tensor(self, points: np.ndarray):
        return self._torch.as_tensor(np.asarray(points), dtype=self._dtype, device=self._device)

    def values(self, points_object: np.ndarray) -> np.ndarray:
        n = len(points_object)
        if n == 0:
            return np.zeros(0)
        if self._bound is None:
            return evaluate_sdf_values(self._decoder, points_object, self._latent)
        record_forward(n)
        return _to_numpy(self._bound.sdf(self._tensor(points_object))).reshape(n)

    def samples(self, points_object: np.ndarray) -> SdfSamples:
        n = len(points_object)
        if self._bound is None or n == 0:
            return evaluate_sdf(self._decoder, points_object, self._latent)
        record_jacobian(n)
        return _samples(n, *self._bound.sdf_and_jacobians(self._tensor(points_object)))


class BoundSdfs:
    """The decoder prepared for several latents at once: `values(parts)` and `samples(parts)`
    take one point array per latent and decode them all in ONE decoder call (each point with
    its own latent's folded biases), so that fits run in lock-step share their calls."""

    def __init__(self, decoder: Any, latents: list[np.ndarray]):
        self._decoder = decoder
        self._latents = [np.asarray(z, dtype=np.float64) for z in latents]
        self._bound = None
        if callable(getattr(type(decoder), "bind", None)) and len(latents) > 1:
            import torch

            self._dtype, self._device = _decoder_tensor_kind(decoder)
            stacked = torch.as_tensor(np.stack(self._latents), dtype=self._dtype)
            self._bound = decoder.bind(stacked.to(self._device))
            self._torch = torch
        else:  # one latent, or a decoder without `bind`: one binding per latent
            self._single = [BoundSdf(decoder, z) for z in self._latents]

    def _inputs(self, parts: list[np.ndarray]):
        torch = self._torch
        counts = [len(part) for part in parts]
        points = torch.as_tensor(np.concatenate(parts), dtype=self._dtype, device=self._device)
        groups = torch.repeat_interleave(
            torch.arange(len(parts), device=self._device),
            torch.as_tensor(counts, device=self._device),
        )
        return points, groups, np.cumsum(counts)[:-1]

    def values(self, parts: list[np.ndarray]) -> list[np.ndarray]:
        """SDF values of `parts[g]` under latent g, for every g."""
        if self._bound is None:
            return [bound.values(part) for bound, part in zip(self._single, parts, strict=True)]
        n = sum(len(part) for part in parts)
        if n == 0:
            return [np.zeros(0) for _ in parts]
        points, groups, splits = self._inputs(parts)
        record_forward(n)
        return np.split(_to_numpy(self._bound.sdf(points, groups)).reshape(n), splits)

    def samples(self, parts: list[np.ndarray]) -> list[SdfSamples]:
        """SDF values and Jacobians of `parts[g]` under latent g, for every g."""
        if self._bound is None:
            return [bound.samples(part) for bound, part in zip(self._single, parts, strict=True)]
        n = sum(len(part) for part in parts)
        if n == 0:
            return [
                evaluate_sdf(self._decoder, part, z)
                for part, z in zip(parts, self._latents, strict=True)
            ]
        points, groups, splits = self._inputs(parts)
        record_jacobian(n)
        every = _samples(n, *self._bound.sdf_and_jacobians(points, groups))
        return [
            SdfSamples(sdf, grad_point, grad_latent)
            for sdf, grad_point, grad_latent in zip(
                np.split(every.sdf, splits),
                np.split(every.grad_point, splits),
                np.split(every.grad_latent, splits),
                strict=True,
            )
        ]
