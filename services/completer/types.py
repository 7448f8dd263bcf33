"""Domain types of one completion: what goes in, what comes out. No gRPC here."""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fruitmap.completer.decoder_work import DecoderWork
from fruitmap.completer.parameters import CompletionParams
from fruitmap.completer.pose_spread import PoseSpread
from fruitmap.geometry.fruit_size import FruitSize


@dataclass
class ViewObservation:
    """One camera view of the fruit (usually a crop around it).

    `K` is the 3x3 pinhole matrix of the (cropped) image; `depth_m` is depth along the optical
    axis in metres (0 = no measurement); `mask` is True on the fruit's pixels.
    """

    K: np.ndarray  # (3, 3) float64
    T_world_camera: np.ndarray  # (4, 4) float64, rigid
    depth_m: np.ndarray  # (H, W) float32
    mask: np.ndarray  # (H, W) bool


class CompletionStatus(enum.Enum):
    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    IMPLAUSIBLE = "implausible"


@dataclass
class CompletionInput:
    species: str
    points_world: np.ndarray  # (N, 3) float64, metres
    views: list[ViewObservation] = field(default_factory=list)
    params: CompletionParams = field(default_factory=CompletionParams)


@dataclass
class CompletionResult:
    species: str
    T_world_object: np.ndarray  # (4, 4) Sim(3), rotation block = scale x R
    scale: float
    latent: np.ndarray  # (C,)
    vertices_world: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32
    status: CompletionStatus
    status_message: str
    iterations: int
    converged: bool
    term_costs: dict[str, float]
    cost_history: list[float]
    timings: dict[str, float]  # "total_s", "initialise_s", "optimise_s", "mesh_s"
    observed_fraction: float = 0.0  # share of the mesh within 4 mm of a point (coverage.py)
    contradicted_fraction: float = 0.0  # share of the mesh the views contradict
    points_contradicted_fraction: float = 0.0  # share of the points they contradict
    # Height, equatorial diameter, volume, mass (fruitmap.geometry.fruit_size); None where
    # unknown (a response of a server that predates it).
    size: FruitSize | None = None
    # Decoder points and calls of this completion (decoder_work.py); in-process only.
    decoder_work: DecoderWork | None = None
    # Axis and centre spread of the fits that explain the data about equally well
    # (pose_spread.py); None with a single fit.
    pose_spread: PoseSpread | None = None


# Called between LM iterations; raises (DeadlineExceededError / CancelledError) to stop.
StopCheck = Callable[[], None]
