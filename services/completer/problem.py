"""The completion problem: residual blocks over one state, decoded in ONE batched call.

`evaluate` gathers every block's query points, calls the decoder once for all of them (the
Jacobians of all points come from a single backward pass), and stacks the rows. `retract` applies
an increment the way the Jacobians assume it: T_object_world <- exp(xi) T_object_world, z <- z + dz.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fruitmap.completer.decoding import SdfSamples, evaluate_sdf
from fruitmap.completer.rendering import RenderBlock
from fruitmap.completer.residual_block import POSE_DOF, FitState, ResidualBlock, TermRows
from fruitmap.geometry import sim3, so3


@dataclass
class Linearisation:
    """All rows at one state, and the decoder's point count (for timing reports)."""

    state: FitState
    terms: list[TermRows]
    decoded_points: int

    def stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(residuals, jacobian, weights, huber thresholds, valid) over all terms."""
        r = np.concatenate([t.residuals for t in self.terms])
        J = np.concatenate([t.jacobian for t in self.terms])
        w = np.concatenate([t.weights for t in self.terms])
        tau = np.concatenate([np.full(len(t.residuals), t.huber) for t in self.terms])
        valid = np.concatenate([t.valid for t in self.terms])
        return r, J, w, tau, valid


@dataclass
class StepTolerances:
    """A step is small when every part of it is below its tolerance (world units)."""

    translation_m: float = 2e-4
    rotation_rad: float = np.deg2rad(0.2)
    log_scale: float = 1e-3
    latent: float = 1e-3


class CompletionProblem:
    def __init__(
        self,
        decoder: Any,
        blocks: list[ResidualBlock],
        *,
        step_tolerances: StepTolerances | None = None,
    ):
        self.decoder = decoder
        self.blocks = blocks
        self.step_tolerances = step_tolerances or StepTolerances()

    @property
    def parameter_count_pose(self) -> int:
        return POSE_DOF

    def evaluate(self, state: FitState) -> Linearisation:
        queries = [block.query_points(state) for block in self.blocks]
        counts = [len(q) for q in queries]
        samples = evaluate_sdf(self.decoder, np.concatenate(queries), state.latent)
        terms: list[TermRows] = []
        start = 0
        for block, count in zip(self.blocks, counts, strict=False):
            part = SdfSamples(
                samples.sdf[start : start + count],
                samples.grad_point[start : start + count],
                samples.grad_latent[start : start + count],
            )
            terms.extend(block.assemble(state, part))
            start += count
        return Linearisation(state, terms, decoded_points=start)

    def retract(self, state: FitState, delta: np.ndarray) -> FitState:
        return FitState(
            T_object_world=sim3.exp(delta[:POSE_DOF]) @ state.T_object_world,
            latent=state.latent + delta[POSE_DOF:],
        )

    def refresh(self, state: FitState) -> bool:
        """Re-place ray samples if the centre drifted; True when the residuals changed."""
        changed = False
        for block in self.blocks:
            if isinstance(block, RenderBlock) and block.sampling_is_stale(state):
                block.set_sampling(state)
                changed = True
        return changed

    def step_is_small(self, before: FitState, after: FitState) -> bool:
        """Change of the object's world pose, scale and latent below the tolerances."""
        tol = self.step_tolerances
        s0, R0, t0 = sim3.split(sim3.inverse(before.T_object_world))
        s1, R1, t1 = sim3.split(sim3.inverse(after.T_object_world))
        rotation = float(np.linalg.norm(so3.log(R1 @ R0.T)))
        latent = float(np.max(np.abs(after.latent - before.latent), initial=0.0))
        return (
            float(np.linalg.norm(t1 - t0)) < tol.translation_m
            and rotation < tol.rotation_rad
            and abs(np.log(s1 / s0)) < tol.log_scale
            and latent < tol.latent
        )
