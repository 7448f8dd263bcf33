"""SdfDecoder: the fast path agrees with autograd of forward(), in float32 and float64."""

from __future__ import annotations

import pytest
import torch

from fruitmap.errors import InvalidArgumentError
from fruitmap.priors.decoder import SdfDecoder, build_decoder

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

ARCHITECTURES = [
    {"hidden_width": 32, "hidden_layers": 3, "skip_layer": None},
    {"hidden_width": 24, "hidden_layers": 4, "skip_layer": 2},
    {"hidden_width": 16, "hidden_layers": 1, "skip_layer": None},
]


def _decoder(dtype: torch.dtype, **kwargs) -> SdfDecoder:
    torch.manual_seed(0)
    return SdfDecoder(latent_size=8, radius_bound_m=0.05, clamp_distance_m=0.03, **kwargs).to(dtype)


def _inputs(dtype: torch.dtype, n: int = 64) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(1)
    points = (torch.rand(n, 3, generator=generator, dtype=dtype) - 0.5) * 0.1
    latent = torch.randn(8, generator=generator, dtype=dtype) * 0.3
    return points, latent


@pytest.mark.parametrize("kwargs", ARCHITECTURES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_jacobians_match_autograd(kwargs, dtype):
    decoder = _decoder(dtype, **kwargs)
    points, latent = _inputs(dtype)
    sdf, d_point, d_latent = decoder.sdf_and_jacobians(points, latent)
    assert sdf.dtype == d_point.dtype == d_latent.dtype == dtype
    assert not sdf.requires_grad and not d_point.requires_grad

    points_ad = points.clone().requires_grad_(True)
    latents_ad = latent.expand(len(points), -1).clone().requires_grad_(True)
    sdf_ad = decoder(points_ad, latents_ad)
    sdf_ad.sum().backward()  # rows are independent: one backward gives every row's gradient
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    torch.testing.assert_close(sdf, sdf_ad.detach(), atol=tol, rtol=tol)
    torch.testing.assert_close(d_point, points_ad.grad, atol=tol * 10, rtol=tol * 10)
    torch.testing.assert_close(d_latent, latents_ad.grad, atol=tol * 10, rtol=tol * 10)


def test_jacobians_match_finite_differences_float64():
    decoder = _decoder(torch.float64, hidden_width=32, hidden_layers=4, skip_layer=2)
    points, latent = _inputs(torch.float64, n=16)
    _, d_point, d_latent = decoder.sdf_and_jacobians(points, latent)
    eps = 1e-7
    for axis in range(3):
        step = torch.zeros(3, dtype=torch.float64)
        step[axis] = eps
        fd = (decoder(points + step, latent) - decoder(points - step, latent)) / (2 * eps)
        torch.testing.assert_close(d_point[:, axis], fd.detach(), atol=1e-6, rtol=1e-5)
    for k in range(8):
        step = torch.zeros(8, dtype=torch.float64)
        step[k] = eps
        fd = (decoder(points, latent + step) - decoder(points, latent - step)) / (2 * eps)
        torch.testing.assert_close(d_latent[:, k], fd.detach(), atol=1e-6, rtol=1e-5)


def test_output_bounded_by_clamp_and_chunking_consistent():
    decoder = _decoder(torch.float32, hidden_width=16, hidden_layers=2)
    points = (torch.rand(10_000, 3) - 0.5) * 2.0  # far outside the radius bound too
    latent = torch.randn(8)
    sdf, _, _ = decoder.sdf_and_jacobians(points, latent)
    assert sdf.abs().max() <= 0.03
    with torch.no_grad():
        torch.testing.assert_close(sdf, decoder(points, latent), atol=1e-6, rtol=1e-5)


def test_architecture_round_trip():
    decoder = _decoder(torch.float32, hidden_width=24, hidden_layers=4, skip_layer=2)
    rebuilt = build_decoder(decoder.architecture)
    assert rebuilt.architecture == decoder.architecture
    assert rebuilt.parameter_count() == decoder.parameter_count()


def test_bad_inputs_raise_typed_errors():
    decoder = _decoder(torch.float32, hidden_width=8, hidden_layers=2)
    with pytest.raises(InvalidArgumentError, match="points"):
        decoder.sdf_and_jacobians(torch.zeros(5, 2), torch.zeros(8))
    with pytest.raises(InvalidArgumentError, match="latent"):
        decoder.sdf_and_jacobians(torch.zeros(5, 3), torch.zeros(5, 8))
    with pytest.raises(InvalidArgumentError, match="latent"):
        decoder(torch.zeros(5, 3), torch.zeros(7))
    with pytest.raises(InvalidArgumentError, match="skip_layer"):
        SdfDecoder(hidden_layers=3, skip_layer=3)
    with pytest.raises(InvalidArgumentError, match="unknown keys"):
        build_decoder({**decoder.architecture, "depth": 3})
