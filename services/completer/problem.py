"""The completion problem: residual blocks over one state.

`evaluate` computes residuals from SDF values only (the decoder's forward pass): this is all
a trial step of the solver needs. `linearise` then adds the Jacobians of an evaluated state with
ONE batched decoder call over every block's points (the per-point gradients w.r.t. point and
latent come from a single backward pass). `retract` applies an increment the way the Jacobians
assume it: T_object_world <- exp(xi) T_object_world, z <- z + dz.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fruitmap.completer.decoding import BoundSdf, SdfSamples
from fruitmap.completer.rendering import RenderBlock
from fruitmap.completer.residual_block import POSE_DOF, FitState, ResidualBlock, TermRows
from fruitmap.geometry import sim3, so3


@dataclass
class Linearisation:
    """All rows at one state; `jacobian` of each term is None until linearised."""

    state: FitState
    terms: list[TermRows]
    decoded_points: int = 0
    token: int = 0
    bound: BoundSdf | None = None  # the decoder bound to state.latent (set by evaluate)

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
    rotation_rad: float = float(np.deg2rad(0.2))
    log_scale: float = 1e-3
    latent: float = 1e-3


class CompletionProblem:
    def __init__(
        self,
        decoder: Any,
        blocks: list[ResidualBlock],
        *,
        step_tolerances: StepTolerances | None = None,
        admissible: Callable[[FitState], bool] | None = None,
    ):
        self.decoder = decoder
        self.blocks = blocks
        self.step_tolerances = step_tolerances or StepTolerances()
        self._admissible = admissible
        self.decoded_values = 0
        self.decoded_jacobians = 0
        self._token = 0

    def evaluate(self, state: FitState) -> Linearisation:
        """Residual rows at `state` from SDF values only (no Jacobians)."""
        counter = [0]
        bound = BoundSdf(self.decoder, state.latent)

        def sdf_values(points: np.ndarray) -> np.ndarray:
            counter[0] += len(points)
            return bound.values(points)

        terms: list[TermRows] = []
        for block in self.blocks:
            terms.extend(block.evaluate_values(state, sdf_values))
        self.decoded_values += counter[0]
        self._token += 1
        return Linearisation(
            state, terms, decoded_points=counter[0], token=self._token, bound=bound
        )

    def linearise(self, lin: Linearisation) -> Linearisation:
        """Add the Jacobians to the rows of the most recent `evaluate`."""
        if lin.token != self._token or lin.bound is None:
            raise RuntimeError("linearise() needs the most recent evaluation of the problem")
        queries = [block.jacobian_points() for block in self.blocks]
        counts = [len(q) for q in queries]
        # The evaluation's binding (the latent folded into the layers' biases) serves here too.
        samples = lin.bound.samples(np.concatenate(queries))
        self.decoded_jacobians += len(samples.sdf)
        jacobians: list[np.ndarray] = []
        start = 0
        for block, count in zip(self.blocks, counts, strict=False):
            part = SdfSamples(
                samples.sdf[start : start + count],
                samples.grad_point[start : start + count],
                samples.grad_latent[start : start + count],
            )
            jacobians.extend(block.jacobian(part))
            start += count
        for term, jacobian in zip(lin.terms, jacobians, strict=True):
            term.jacobian = jacobian
        return lin

    def admissible(self, state: FitState) -> bool:
        """Whether the solver may step to `state` (all states without a bound)."""
        return self._admissible is None or self._admissible(state)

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
        s0, R0, t0 = sim3.split(before.T_world_object)
        s1, R1, t1 = sim3.split(after.T_world_object)
        rotation = float(np.linalg.norm(so3.log(R1 @ R0.T)))
        latent = float(np.max(np.abs(after.latent - before.latent), initial=0.0))
        return (
            float(np.linalg.norm(t1 - t0)) < tol.translation_m
            and rotation < tol.rotation_rad
            and abs(np.log(s1 / s0)) < tol.log_scale
            and latent < tol.latent
        )
