"""The DeepSDF decoder D(x, z) -> signed distance, sized for CPU.

A ReLU MLP as in DeepSDF (Park et al., CVPR 2019), made small: a few layers of modest width, the
input [x / R, z] optionally concatenated again at one hidden layer (DeepSDF's skip connection),
and a tanh output scaled to ± clamp distance, so the SDF is bounded like the clamped training
targets. Points are object-frame metres; they are divided by the species' radius bound R inside,
so every species sees inputs in the unit ball.

The completer's hot path, `sdf_and_jacobians`, evaluates one latent over many points: the latent
part of every layer that sees z is folded into that layer's bias once (W_x x + (W_z z + b)), and
the Jacobians w.r.t. point and latent come from a hand-written backward pass through the ReLU
masks (d out / d in = W_L diag(active) ... W_1 diag(active) W_0), with no autograd graph.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from fruitmap.errors import InvalidArgumentError

# Rows per block of the fast path (see SdfDecoder.sdf_and_jacobians).
_CHUNK_ROWS = 4096

ARCHITECTURE_KEYS = (
    "latent_size",
    "hidden_width",
    "hidden_layers",
    "skip_layer",
    "radius_bound_m",
    "clamp_distance_m",
)


class SdfDecoder(nn.Module):
    """D(x, z): object-frame points in metres and a shape latent to a signed distance in metres.

    Args:
        latent_size: C, the size of the shape code.
        hidden_width: units per hidden layer.
        hidden_layers: number of hidden (ReLU) layers, >= 1.
        skip_layer: index (1 .. hidden_layers-1) of the hidden layer whose input is
            [h, x / R, z] (DeepSDF's skip connection), or None for a plain MLP.
        radius_bound_m: R; points are divided by it so that the fruit lies in the unit ball.
        clamp_distance_m: delta; the output is delta * tanh(.), within ± delta.
    """

    def __init__(
        self,
        *,
        latent_size: int = 32,
        hidden_width: int = 128,
        hidden_layers: int = 4,
        skip_layer: int | None = None,
        radius_bound_m: float = 0.08,
        clamp_distance_m: float = 0.1,
    ):
        super().__init__()
        if latent_size < 1 or hidden_width < 1 or hidden_layers < 1:
            raise InvalidArgumentError(
                "latent_size, hidden_width and hidden_layers must be >= 1",
                reason="BAD_ARCHITECTURE",
            )
        if skip_layer is not None and not 1 <= skip_layer < hidden_layers:
            raise InvalidArgumentError(
                f"skip_layer must be None or in 1..{hidden_layers - 1}, got {skip_layer}",
                reason="BAD_ARCHITECTURE",
            )
        if not (radius_bound_m > 0 and clamp_distance_m > 0):
            raise InvalidArgumentError(
                "radius_bound_m and clamp_distance_m must be > 0", reason="BAD_ARCHITECTURE"
            )
        self.latent_size = int(latent_size)
        self.hidden_width = int(hidden_width)
        self.hidden_layers = int(hidden_layers)
        self.skip_layer = None if skip_layer is None else int(skip_layer)
        self.radius_bound_m = float(radius_bound_m)
        self.clamp_distance_m = float(clamp_distance_m)
        input_size = 3 + self.latent_size
        layers = []
        for index in range(self.hidden_layers):
            if index == 0:
                fan_in = input_size
            elif index == self.skip_layer:
                fan_in = self.hidden_width + input_size
            else:
                fan_in = self.hidden_width
            layers.append(nn.Linear(fan_in, self.hidden_width))
        self.hidden = nn.ModuleList(layers)
        self.output = nn.Linear(self.hidden_width, 1)

    @property
    def architecture(self) -> dict[str, Any]:
        """Keyword arguments that rebuild this decoder: SdfDecoder(**decoder.architecture)."""
        return {
            "latent_size": self.latent_size,
            "hidden_width": self.hidden_width,
            "hidden_layers": self.hidden_layers,
            "skip_layer": self.skip_layer,
            "radius_bound_m": self.radius_bound_m,
            "clamp_distance_m": self.clamp_distance_m,
        }

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def _check(self, points: Tensor, latent: Tensor, batched_latent: bool) -> tuple[Tensor, Tensor]:
        if points.ndim != 2 or points.shape[1] != 3:
            raise InvalidArgumentError(
                f"points must be (N,3), got {tuple(points.shape)}", reason="BAD_POINTS"
            )
        C = self.latent_size
        ok = latent.shape == (C,) or (batched_latent and latent.shape == (points.shape[0], C))
        if not ok:
            expected = f"({C},)" + (f" or ({points.shape[0]},{C})" if batched_latent else "")
            raise InvalidArgumentError(
                f"latent must be {expected}, got {tuple(latent.shape)}", reason="BAD_LATENT"
            )
        weight = self.output.weight
        return (
            points.to(device=weight.device, dtype=weight.dtype),
            latent.to(device=weight.device, dtype=weight.dtype),
        )

    def forward(self, points: Tensor, latent: Tensor) -> Tensor:
        """SDF (N,) in metres at `points` (N,3) for one latent (C,) or one per point (N,C).

        Differentiable w.r.t. everything (training and tests use it).
        """
        points, latent = self._check(points, latent, batched_latent=True)
        x = points / self.radius_bound_m
        if latent.ndim == 1:
            latent = latent.expand(points.shape[0], -1)
        inputs = torch.cat([x, latent], dim=1)
        h = inputs
        for index, layer in enumerate(self.hidden):
            if index == self.skip_layer:
                h = torch.cat([h, inputs], dim=1)
            h = torch.relu(layer(h))
        return self.clamp_distance_m * torch.tanh(self.output(h).squeeze(1))

    def _split(self, index: int) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(W_h, W_x, W_z, b) of hidden layer `index`; W_h is empty for the first layer."""
        layer = self.hidden[index]
        weight = layer.weight
        offset = 0 if index == 0 else self.hidden_width
        return (
            weight[:, :offset],
            weight[:, offset : offset + 3],
            weight[:, offset + 3 :],
            layer.bias,
        )

    @torch.no_grad()
    def sdf(self, points: Tensor, latent: Tensor) -> Tensor:
        """SDF (N,) for one latent (C,), the fast path without Jacobians (meshing, rendering)."""
        points, latent = self._check(points, latent, batched_latent=False)
        return self.bind(latent).sdf(points)

    @torch.no_grad()
    def sdf_and_jacobians(self, points: Tensor, latent: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """SDF (N,), dSDF/dpoint (N,3) and dSDF/dlatent (N,C) for one latent (C,), in one pass.

        Rows are independent, so the per-point Jacobians come from one hand-written backward pass
        over all points. Same dtype as the decoder's parameters (float32 or float64); no graph.
        """
        points, latent = self._check(points, latent, batched_latent=False)
        return self.bind(latent).sdf_and_jacobians(points)

    @torch.no_grad()
    def bind(self, latent: Tensor) -> LatentBoundDecoder:
        """D(., z) for one latent (C,), or for G latents (G, C) of which each point names one
        (`groups` of the bound decoder's calls): the fast paths, prepared once for many calls."""
        weight = self.output.weight
        latent = torch.as_tensor(latent).to(device=weight.device, dtype=weight.dtype)
        if latent.shape[-1:] != (self.latent_size,) or latent.ndim not in (1, 2):
            raise InvalidArgumentError(
                f"latent must be ({self.latent_size},) or (G, {self.latent_size}), got "
                f"{tuple(latent.shape)}",
                reason="BAD_LATENT",
            )
        return LatentBoundDecoder(self, latent)


class LatentBoundDecoder:
    """An SdfDecoder with its latent fixed: the latent part of every layer that sees z is folded
    into that layer's bias once (W_x x + (W_z z + b)) and the weights are kept transposed, so a
    call costs only the per-point work. Valid while the decoder's weights do not change.

    Bound to G latents (G, C), a call's `groups` (N,) names each point's latent, and the rows
    take their group's bias: several fits decode in one call (the lock-step solves of
    fruitmap.completer.lockstep)."""

    def __init__(self, decoder: SdfDecoder, latent: Tensor):
        self.radius_bound_m = decoder.radius_bound_m
        self.clamp_distance_m = decoder.clamp_distance_m
        self.latent_size = decoder.latent_size
        input_layers = {0, decoder.skip_layer}
        # Per hidden layer: (W_h, W_x, W_z, bias with W_z z folded in); W_h is None for layer 0,
        # W_x and W_z are None for layers that do not see the input.
        self.layers: list[tuple] = []
        for index, layer in enumerate(decoder.hidden):
            if index in input_layers:
                W_h, W_x, W_z, b = decoder._split(index)
                if latent.ndim == 1:
                    bias = torch.addmv(b, W_z, latent)
                else:
                    bias = torch.addmm(b, latent, W_z.t())  # (G, H): one bias per latent
                self.layers.append((W_h if index > 0 else None, W_x, W_z, bias))
            else:
                self.layers.append((layer.weight, None, None, layer.bias))
        self.transposed = [
            (None if W_h is None else W_h.t(), None if W_x is None else W_x.t())
            for W_h, W_x, _, _ in self.layers
        ]
        self.output_weight = decoder.output.weight[0]
        self.output_bias = decoder.output.bias

    def _groups_checked(self, points: Tensor, groups: Tensor | None) -> Tensor | None:
        grouped = self.layers[0][3].ndim == 2
        if grouped != (groups is not None):
            raise InvalidArgumentError(
                "a decoder bound to several latents needs each point's group, and only it",
                reason="BAD_LATENT",
            )
        if groups is not None and groups.shape != (points.shape[0],):
            raise InvalidArgumentError(
                f"groups must be ({points.shape[0]},), got {tuple(groups.shape)}",
                reason="BAD_LATENT",
            )
        return groups

    @torch.no_grad()
    def sdf(self, points: Tensor, groups: Tensor | None = None) -> Tensor:
        """SDF (N,) at object-frame points (N,3) in metres (`groups`: see the class)."""
        groups = self._groups_checked(points, groups)
        sdf = points.new_empty(points.shape[0])
        for start in range(0, points.shape[0], _CHUNK_ROWS):
            stop = start + _CHUNK_ROWS
            rows = None if groups is None else groups[start:stop]
            self._chunk(points[start:stop], sdf[start:stop], None, None, rows)
        return sdf

    @torch.no_grad()
    def sdf_and_jacobians(
        self, points: Tensor, groups: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """SDF (N,), dSDF/dpoint (N,3) and dSDF/dlatent (N,C) in one pass (see SdfDecoder)."""
        groups = self._groups_checked(points, groups)
        n = points.shape[0]
        sdf = points.new_empty(n)
        d_x = points.new_empty(n, 3)
        d_z = points.new_empty(n, self.latent_size)
        # Chunks keep the (chunk, H) activations in cache: the element-wise steps, not the
        # matrix products, dominate on CPU (4096-row blocks were the fastest in quick tests).
        for start in range(0, n, _CHUNK_ROWS):
            stop = min(start + _CHUNK_ROWS, n)
            rows = None if groups is None else groups[start:stop]
            self._chunk(points[start:stop], sdf[start:stop], d_x[start:stop], d_z[start:stop], rows)
        return sdf, d_x, d_z

    def _chunk(
        self,
        points: Tensor,
        sdf: Tensor,
        d_x: Tensor | None,
        d_z: Tensor | None,
        groups: Tensor | None = None,
    ) -> None:
        x = points / self.radius_bound_m
        active: list[Tensor] = []
        h = x
        for (W_h_t, W_x_t), (_, _, _, bias) in zip(self.transposed, self.layers, strict=True):
            if groups is not None and bias.ndim == 2:
                bias = bias[groups]  # each row its latent's bias
            if W_h_t is None:
                pre = torch.addmm(bias, x, W_x_t)
            else:
                pre = torch.addmm(bias, h, W_h_t)
                if W_x_t is not None:
                    pre.addmm_(x, W_x_t)
            h = pre.clamp_min_(0.0)  # ReLU in place; h > 0 marks the active units
            if d_x is not None:
                active.append(h)
        t = torch.tanh(torch.addmv(self.output_bias, h, self.output_weight))
        torch.mul(t, self.clamp_distance_m, out=sdf)
        if d_x is None or d_z is None:
            return

        # Backward: g = dSDF / d(pre-activation of the current layer), (rows, H).
        d_out = (1.0 - t * t).mul_(self.clamp_distance_m / self.radius_bound_m)
        g = d_out[:, None] * self.output_weight  # / R: points entered as x / R
        d_x.zero_()
        d_z.zero_()
        for index in range(len(self.layers) - 1, -1, -1):
            W_h, W_x, W_z, _ = self.layers[index]
            # ReLU backward in one op (as autograd does): g where the unit was active, else 0.
            g = torch.ops.aten.threshold_backward(g, active[index], 0.0)
            if W_x is not None:
                d_x.addmm_(g, W_x)
                d_z.addmm_(g, W_z)
            if W_h is None:
                break
            g = g @ W_h
        # g carried the 1 / R of the point input; undo it for the latent, which enters unscaled.
        d_z.mul_(self.radius_bound_m)


def build_decoder(architecture: dict[str, Any]) -> SdfDecoder:
    """An untrained SdfDecoder from an architecture dict; InvalidArgumentError on bad keys."""
    missing = [key for key in ARCHITECTURE_KEYS if key not in architecture]
    unknown = [key for key in architecture if key not in ARCHITECTURE_KEYS]
    if missing or unknown:
        raise InvalidArgumentError(
            f"architecture dict: missing keys {missing}, unknown keys {unknown}",
            reason="BAD_ARCHITECTURE",
        )
    return SdfDecoder(**architecture)
