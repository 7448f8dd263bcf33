"""Fits in lock-step: a decoder bound to several latents, and solves decoded together.

In float64 the batch a point is decoded in changes its value by ~1e-16 at most, so the
lock-step fits must end where the fits run one by one end: same states, costs and iterations.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

import fruitmap.completer.pipeline as pipeline
from fruitmap.completer import lm, lockstep
from fruitmap.completer.decoding import BoundSdf, BoundSdfs
from fruitmap.completer.initialisation import mean_shape_extent
from fruitmap.completer.problem import CompletionProblem
from fruitmap.completer.regulariser import LatentBlock
from fruitmap.completer.request_codec import input_from_request, request_from_input
from fruitmap.completer.residual_block import FitState
from fruitmap.completer.residuals_surface import SurfaceBlock
from fruitmap.errors import CancelledError, InvalidArgumentError
from fruitmap.evaluation.partial_fruit_cases import make_case
from fruitmap.geometry import so3
from fruitmap.priors.decoder import SdfDecoder
from fruitmap.priors.prior import load_prior

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def _decoder() -> SdfDecoder:
    torch.manual_seed(0)
    return SdfDecoder(
        latent_size=8, hidden_width=24, hidden_layers=4, skip_layer=2, radius_bound_m=0.05
    ).to(torch.float64)


def test_a_decoder_bound_to_several_latents_decodes_each_point_with_its_own():
    decoder = _decoder()
    generator = torch.Generator().manual_seed(1)
    latents = torch.randn(3, 8, generator=generator, dtype=torch.float64) * 0.3
    points = (torch.rand(50, 3, generator=generator, dtype=torch.float64) - 0.5) * 0.1
    groups = torch.tensor([0] * 20 + [2] * 25 + [1] * 5)
    sdf, d_x, d_z = decoder.bind(latents).sdf_and_jacobians(points, groups)
    values = decoder.bind(latents).sdf(points, groups)
    for g in range(3):
        rows = groups == g
        one = decoder.bind(latents[g])
        expected = one.sdf_and_jacobians(points[rows])
        torch.testing.assert_close(sdf[rows], expected[0], atol=1e-14, rtol=1e-12)
        torch.testing.assert_close(d_x[rows], expected[1], atol=1e-13, rtol=1e-12)
        torch.testing.assert_close(d_z[rows], expected[2], atol=1e-13, rtol=1e-12)
        torch.testing.assert_close(values[rows], expected[0], atol=1e-14, rtol=1e-12)


def test_groups_are_required_exactly_when_several_latents_are_bound():
    decoder = _decoder()
    points = torch.zeros(4, 3, dtype=torch.float64)
    with pytest.raises(InvalidArgumentError, match="group"):
        decoder.bind(torch.zeros(2, 8, dtype=torch.float64)).sdf(points)
    with pytest.raises(InvalidArgumentError, match="group"):
        decoder.bind(torch.zeros(8, dtype=torch.float64)).sdf(points, torch.zeros(4, dtype=int))
    with pytest.raises(InvalidArgumentError, match="groups must be"):
        decoder.bind(torch.zeros(2, 8, dtype=torch.float64)).sdf(points, torch.zeros(3, dtype=int))
    with pytest.raises(InvalidArgumentError, match="latent must be"):
        decoder.bind(torch.zeros(2, 3, 8, dtype=torch.float64))


def test_bound_sdfs_split_one_call_back_into_its_parts_empty_ones_included():
    decoder = _decoder()
    rng = np.random.default_rng(2)
    latents = [rng.normal(size=8) * 0.3 for _ in range(3)]
    parts = [rng.uniform(-0.05, 0.05, (n, 3)) for n in (7, 0, 12)]
    values = BoundSdfs(decoder, latents).values(parts)
    samples = BoundSdfs(decoder, latents).samples(parts)
    assert [len(v) for v in values] == [7, 0, 12]
    for latent, part, value, sample in zip(latents, parts, values, samples, strict=True):
        single = BoundSdf(decoder, latent)
        np.testing.assert_allclose(value, single.values(part), atol=1e-14)
        expected = single.samples(part)
        np.testing.assert_allclose(sample.sdf, expected.sdf, atol=1e-14)
        np.testing.assert_allclose(sample.grad_latent, expected.grad_latent, atol=1e-13)


def _surface_problem(decoder) -> CompletionProblem:
    rng = np.random.default_rng(3)
    direction = rng.normal(size=(400, 3))
    points = 0.03 * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    blocks = [SurfaceBlock(points, weight=1.0, huber_m=0.002), LatentBlock(8, weight=1e-4)]
    return CompletionProblem(decoder, blocks)


def test_solves_in_lock_step_end_where_solves_one_by_one_end():
    decoder = _decoder()
    problem = _surface_problem(decoder)
    starts = [
        FitState(np.diag([1.0, 1.0, 1.0, 1.0]) @ _rotated(angle), np.full(8, 0.05 * (i + 1)))
        for i, angle in enumerate([0.0, 0.4, 1.2, 2.5])
    ]
    settings = lm.LmSettings(max_iterations=15)
    one_by_one = [lm.solve(problem, state, settings) for state in starts]
    together = lockstep.solve_together(lockstep.copies(problem, len(starts)), starts, settings)
    for a, b in zip(one_by_one, together, strict=True):
        assert (a.iterations, a.accepted_steps, a.status) == (
            b.iterations,
            b.accepted_steps,
            b.status,
        )
        np.testing.assert_allclose(b.state.T_object_world, a.state.T_object_world, atol=1e-9)
        np.testing.assert_allclose(b.state.latent, a.state.latent, atol=1e-9)
        assert b.cost == pytest.approx(a.cost, rel=1e-9)


def _rotated(angle: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = so3.exp(np.array([angle, 0.3 * angle, 0.0]))
    return T


def test_a_stop_check_stops_the_solves_in_lock_step():
    problem = _surface_problem(_decoder())
    calls = []

    def stop_check():
        calls.append(1)
        if len(calls) > 5:
            raise CancelledError("the client cancelled the call")

    starts = [FitState(_rotated(a), np.zeros(8)) for a in (0.0, 1.0, 2.0)]
    with pytest.raises(CancelledError):
        lockstep.solve_together(
            lockstep.copies(problem, 3), starts, lm.LmSettings(max_iterations=50), stop_check
        )


@pytest.fixture
def float64_strawberry():
    prior = copy.deepcopy(load_prior("strawberry"))
    prior.decoder.to(torch.float64)
    mean_shape_extent(prior)  # decoded once per prior: not in either completion's work
    return prior


def test_a_completion_with_restarts_is_the_same_in_lock_step(float64_strawberry, monkeypatch):
    # Strawberry 2000 of the third set is mostly unseen: its fit is refitted from 5 rotations.
    case = make_case("strawberry", 0, count=20, first=2000)
    inp = input_from_request(request_from_input(case.inp))
    inp = dataclasses.replace(inp, params=inp.params.updated(spread_below_coverage=0.6))
    monkeypatch.setattr(pipeline, "LOCKSTEP_FITS", False)
    one_by_one = pipeline.complete(inp, float64_strawberry)
    monkeypatch.setattr(pipeline, "LOCKSTEP_FITS", True)
    together = pipeline.complete(inp, float64_strawberry)
    assert one_by_one.pose_spread is not None  # the refits ran
    assert together.status_message == one_by_one.status_message
    assert together.iterations == one_by_one.iterations
    np.testing.assert_allclose(together.T_world_object, one_by_one.T_world_object, atol=1e-8)
    np.testing.assert_allclose(together.latent, one_by_one.latent, atol=1e-8)
    # The same decoder work in fewer, larger calls.
    work_a, work_b = one_by_one.decoder_work, together.decoder_work
    assert work_b.forward_points == work_a.forward_points
    assert work_b.forward_calls < work_a.forward_calls
