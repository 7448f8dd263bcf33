"""Analytic Jacobians of every completer term against central finite differences (float64)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from completer_support import SphereMlpDecoder, look_at_camera, sphere_view

from fruitmap.completer import rendering
from fruitmap.completer.problem import CompletionProblem
from fruitmap.completer.regulariser import LatentBlock
from fruitmap.completer.rendering import RenderBlock, render, sample_rays
from fruitmap.completer.residual_block import FitState
from fruitmap.completer.residuals_surface import SurfaceBlock
from fruitmap.geometry import sim3, so3

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

LATENT = 8


def _state(rng: np.random.Generator) -> FitState:
    T_world_object = sim3.from_parts(1.1, so3.exp([0.3, -0.2, 0.4]), [0.01, -0.005, 0.5])
    return FitState(sim3.inverse(T_world_object), 0.3 * rng.normal(size=LATENT))


def _problem(rng: np.random.Generator, state: FitState, term: str) -> CompletionProblem:
    decoder = SphereMlpDecoder(latent_size=LATENT).double()
    if term == "surface":
        directions = rng.normal(size=(300, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        points = sim3.act(sim3.inverse(state.T_object_world), 0.04 * directions)
        points += 0.002 * rng.normal(size=points.shape)
        return CompletionProblem(decoder, [SurfaceBlock(points, weight=1.0, huber_m=0.01)])
    if term == "latent":
        return CompletionProblem(decoder, [LatentBlock(LATENT, weight=0.5)])
    centre = sim3.inverse(state.T_object_world)[:3, 3]
    views = [
        sphere_view(look_at_camera(centre + offset, centre), centre, 0.046)
        for offset in ([0.0, -0.35, 0.05], [0.2, -0.3, 0.0])
    ]
    rays = sample_rays(views, foreground_pixels=60, background_pixels=60, padding_px=6, rng=rng)
    block = RenderBlock(
        rays,
        samples_per_ray=30,
        # The test SDF is ~0.08 at the sphere's edge, so a sample crossing the edge (where decoding
        # stops and the clamp takes over) changes o by < 1e-8: no artificial jump in the test.
        radius_bound_m=0.12,
        clamp_distance_m=0.1,
        surface_noise_m=0.004,  # wider than the paper's 1 mm so that many samples carry gradient
        occlusion_threshold_m=0.03,
        depth_weight=1.0,
        mask_weight=1.0,
        depth_huber_m=0.05,
        use_depth=term == "depth",
        use_mask=term in ("mask", "traced"),
        # Exact model for the finite differences: decode every sample, keep every Jacobian.
        trace=term == "traced",
        jacobian_tolerance=0.0,
    )
    block.set_sampling(state)
    return CompletionProblem(decoder, [block])


@pytest.mark.parametrize("term", ["surface", "depth", "mask", "latent"])
def test_jacobian_matches_finite_differences(term: str) -> None:
    rng = np.random.default_rng(3)
    state = _state(rng)
    problem = _problem(rng, state, term)
    (rows,) = problem.linearise(problem.evaluate(state)).terms
    assert rows.name == term
    assert np.abs(rows.jacobian).max() > 0.0
    eps = 1e-6
    numeric = np.zeros_like(rows.jacobian)
    for i in range(rows.jacobian.shape[1]):
        delta = np.zeros(rows.jacobian.shape[1])
        delta[i] = eps
        plus = problem.evaluate(problem.retract(state, delta)).terms[0].residuals
        minus = problem.evaluate(problem.retract(state, -delta)).terms[0].residuals
        numeric[:, i] = (plus - minus) / (2 * eps)
    error = np.linalg.norm(numeric - rows.jacobian) / np.linalg.norm(numeric)
    assert error <= 1e-4, f"{term}: relative error {error:.2e}"
    # Every column block (translation, rotation, scale, latent) is checked, not only the sum.
    for columns in (slice(0, 3), slice(3, 6), slice(6, 7), slice(7, None)):
        scale = np.linalg.norm(numeric[:, columns])
        if scale > 1e-8 * np.linalg.norm(numeric):
            block_error = np.linalg.norm(numeric[:, columns] - rows.jacobian[:, columns]) / scale
            assert block_error <= 1e-4, f"{term} columns {columns}: {block_error:.2e}"


def _mask_rows_exact_and(**changes):
    """The mask rows of the exact model and of a second block on the same rays and state with
    `changes` set (its attributes, e.g. trace, jacobian_tolerance); and both blocks."""
    rng = np.random.default_rng(3)
    state = _state(rng)
    exact = _problem(rng, state, "mask")
    other = _problem(np.random.default_rng(3), state, "mask")
    other.blocks[0].rays = exact.blocks[0].rays
    other.blocks[0].set_sampling(state)
    for name, value in changes.items():
        setattr(other.blocks[0], name, value)
    (a,) = exact.linearise(exact.evaluate(state)).terms
    (b,) = other.linearise(other.evaluate(state)).terms
    return a, b, exact.blocks[0], other.blocks[0]


def test_traced_rendering_matches_decoding_every_sample() -> None:
    a, b, exact, traced = _mask_rows_exact_and(trace=True)
    assert traced.decoded_samples < 0.7 * exact.decoded_samples
    # Each skipped sample has o < e^-8 (3e-4): a few of them per ray.
    np.testing.assert_allclose(b.residuals, a.residuals, atol=2e-3)
    assert np.linalg.norm(b.jacobian - a.jacobian) <= 1e-3 * np.linalg.norm(a.jacobian)


def test_the_default_jacobian_tolerance_keeps_the_jacobian_within_two_percent() -> None:
    # Decision 034: samples whose derivative coefficient is below 1e-2 of the largest are left
    # out of the Jacobian (not of the residuals).
    a, b, exact, default = _mask_rows_exact_and(jacobian_tolerance=rendering.JACOBIAN_TOLERANCE)
    np.testing.assert_array_equal(b.residuals, a.residuals)
    assert np.linalg.norm(b.jacobian - a.jacobian) <= 0.02 * np.linalg.norm(a.jacobian)
    assert len(default.jacobian_points()) < 0.5 * len(exact.jacobian_points())


def test_render_derivatives_match_finite_differences_with_saturated_occupancy() -> None:
    # o_i -> 1 inside the fruit: the derivatives must stay exact (no division by 1 - o_i).
    rng = np.random.default_rng(0)
    occupancy = rng.uniform(0.0, 1.0, size=(5, 12))
    occupancy[:, 6:] = 1.0 - 1e-13
    occupancy[0, 3] = 1.0
    first, step = rng.uniform(0.3, 0.5, 5), rng.uniform(0.002, 0.01, 5)
    rendered = render(occupancy, first, step)
    eps = 1e-7
    for k in range(occupancy.shape[1]):
        plus, minus = occupancy.copy(), occupancy.copy()
        plus[:, k] += eps
        minus[:, k] -= eps
        a, b = render(plus, first, step), render(minus, first, step)
        np.testing.assert_allclose(
            (a.depth - b.depth) / (2 * eps), rendered.d_depth_d_occupancy[:, k], atol=1e-7
        )
        np.testing.assert_allclose(
            (a.mask - b.mask) / (2 * eps), rendered.d_mask_d_occupancy[:, k], atol=1e-7
        )
    assert np.all(np.isfinite(rendered.d_depth_d_occupancy))


def test_render_weights_sum_to_one_and_depth_is_expected_termination() -> None:
    rng = np.random.default_rng(1)
    occupancy = rng.uniform(0.0, 1.0, size=(4, 10))
    first, step = np.full(4, 0.4), np.full(4, 0.01)
    rendered = render(occupancy, first, step)
    transmittance = np.concatenate([np.ones((4, 1)), np.cumprod(1 - occupancy, axis=1)], axis=1)
    alpha = np.concatenate([occupancy * transmittance[:, :-1], transmittance[:, -1:]], axis=1)
    np.testing.assert_allclose(alpha.sum(axis=1), 1.0)
    depths = first[:, None] + step[:, None] * np.arange(11)
    np.testing.assert_allclose(rendered.depth, np.sum(alpha * depths, axis=1))
    np.testing.assert_allclose(rendered.mask, alpha[:, :10].sum(axis=1))


def test_decoder_is_float64_in_the_finite_difference_tests() -> None:
    decoder = SphereMlpDecoder(latent_size=LATENT).double()
    sdf, _, _ = decoder.sdf_and_jacobians(
        torch.zeros(2, 3, dtype=torch.float64), torch.zeros(LATENT, dtype=torch.float64)
    )
    assert sdf.dtype == torch.float64
