"""The completion problem: residual blocks over one state.

`evaluate` computes residuals from SDF values only (the decoder's forward pass): this is all
a trial step of the solver needs. `linearise` then adds the Jacobians of an evaluated state with
ONE batched decoder call over every block's points (the per-point gradients w.r.t. point and
latent come from a single backward pass). `evaluate_steps` and `jacobian_queries` /
`with_jacobians` are the same two phases with the decoding left to the caller, who may decode
several fits in one call (fruitmap.completer.lockstep). `retract` applies an increment the way
the Jacobians assume it: T_object_world <- exp(xi) T_object_world, z <- z + dz.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import numpy as np

from fruitmap.completer.decoding import BoundSdf, SdfSamples
from fruitmap.completer.rendering import RenderBlock
from fruitmap.completer.residual_block import (
    POSE_DOF,
    FitState,
    ResidualBlock,
    TermRows,
)
from fruitmap.completer.steps import run_steps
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

    def evaluate_steps(self, state: FitState) -> Generator[np.ndarray, np.ndarray, Linearisation]:
        """Residual rows at `state` from SDF values only (no Jacobians), as a generator: yields
        the object-frame points whose SDF under `state.latent` it needs, receives the values."""
        decoded = 0
        terms: list[TermRows] = []
        for block in self.blocks:
            steps = block.evaluate_steps(state)
            values = None
            while True:
                try:
                    points = steps.send(values)
                except StopIteration as done:
                    terms.extend(done.value)
                    break
                decoded += len(points)
                values = yield points
        self.decoded_values += decoded
        self._token += 1
        return Linearisation(state, terms, decoded_points=decoded, token=self._token)

    def evaluate(self, state: FitState) -> Linearisation:
        """Residual rows at `state` from SDF values only (no Jacobians)."""
        bound = BoundSdf(self.decoder, state.latent)
        lin = run_steps(self.evaluate_steps(state), bound.values)
        lin.bound = bound
        return lin

    def jacobian_queries(self, lin: Linearisation) -> np.ndarray:
        """The points whose SDF Jacobians the rows of `lin` (the most recent evaluation) need."""
        if lin.token != self._token:
            raise RuntimeError("linearise() needs the most recent evaluation of the problem")
        return np.concatenate([block.jacobian_points() for block in self.blocks])

    def with_jacobians(self, lin: Linearisation, samples: SdfSamples) -> Linearisation:
        """`lin` with each term's Jacobian, from the decoder's samples at `jacobian_queries`."""
        jacobians: list[np.ndarray] = []
        start = 0
        for block in self.blocks:
            count = len(block.jacobian_points())
            part = SdfSamples(
                samples.sdf[start : start + count],
                samples.grad_point[start : start + count],
                samples.grad_latent[start : start + count],
            )
            jacobians.extend(block.jacobian(part))
            start += count
        self.decoded_jacobians += start
        for term, jacobian in zip(lin.terms, jacobians, strict=True):
            term.jacobian = jacobian
        return lin

    def linearise(self, lin: Linearisation) -> Linearisation:
        """Add the Jacobians to the rows of the most recent `evaluate`."""
        queries = self.jacobian_queries(lin)
        if lin.bound is None:
            raise RuntimeError("linearise() needs an evaluation made by evaluate()")
        # The evaluation's binding (the latent folded into the layers' biases) serves here too.
        return self.with_jacobians(lin, lin.bound.samples(queries))

    def admissible(self, state: FitState) -> bool:
        """Whether the solver may step to `state` (all states without a bound)."""
        return self._admissible is None or self._admissible(state)

    def retract(self, state: FitState, delta: np.ndarray) -> FitState:
        return FitState(
            T_object_world=sim3.exp(delta[:POSE_DOF]) @ state.T_object_world,
            latent=state.latent + delta[POSE_DOF:],
        )

    def place_samples(self, state: FitState) -> None:
        """Place every view's ray samples around `state`'s centre (a fit from a new start)."""
        for block in self.blocks:
            if isinstance(block, RenderBlock):
                block.set_sampling(state)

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
