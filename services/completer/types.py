"""Domain types of one completion: what goes in, what comes out. No gRPC here."""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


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


@dataclass
class CompletionParams:
    """Completer settings; defaults are the paper's (Sec. IV) unless a comment says otherwise.

    `PRESETS["paper"]` restores the paper's values where ours differ (docs/completer.md).
    """

    surface_weight: float = 1.0
    depth_weight: float = 0.05
    mask_weight: float = 0.0002
    # None = the species' value (fruitmap.species: 3e-5 sweet pepper, 2e-4 strawberry; the
    # paper: 0.0005). At the paper's weight ||z||^2 outweighs the data terms with our priors;
    # the weight depends on the prior and was measured for each shipped one (docs/completer.md).
    latent_weight: float | None = None
    max_iterations: int = 50
    surface_points: int = 2000
    # Paper: G_f = G_b = 300 pixels per view, N = 30 samples per ray. On a 2-core CPU that costs
    # ~0.85 s per fruit; 100 + 100 pixels and N = 20 cost about half, at the same accuracy on the
    # benchmark cases (docs/benchmarks.md, `paper` variant side by side).
    foreground_pixels: int = 100
    background_pixels: int = 100
    ray_samples: int = 20
    occlusion_threshold_m: float = 0.03
    surface_noise_m: float = 0.001
    mesh_resolution_m: float | None = None  # None: the species' default
    damping: float = 0.1
    seed: int = 0
    use_surface_term: bool = True
    use_depth_term: bool = True
    use_mask_term: bool = True
    use_latent_term: bool = True
    # Added by the completer core (not in the paper's Sec. IV list):
    # Huber thresholds, applied from LM iteration `huber_start_iteration` on (reference: 2).
    # Depth: the reference's 5 cm. Surface: None = the species' value (fruitmap.species: 5 mm
    # sweet pepper, 3 mm strawberry) instead of the reference's 1 cm, which let the leaf points
    # that survive the clean-up pull small fruits (docs/completer.md).
    surface_huber_m: float | None = None
    depth_huber_m: float = 0.05
    huber_start_iteration: int = 2
    # Rotation hypotheses (upright + tilted ones), each fitted for a few points-only iterations;
    # the best one starts the full optimisation. 1 = upright only.
    rotation_hypotheses: int = 3
    hypothesis_iterations: int | None = None  # None = the species' (fruitmap.species)
    hypothesis_tilt_deg: float = 30.0
    # Pixels around the mask's bounding box where background pixels are drawn (reference: 20).
    background_padding_px: int = 20
    cluster_eps_m: float = 0.01
    # Drop the points that a view contradicts (seen through, or seen but not in the mask) before
    # the cluster clean-up (view_consistency.py); None = the species' default (fruitmap.species).
    view_consistency: bool | None = None
    # LM stops when an accepted step lowers the cost by less than this fraction, or when two
    # linearisations in a row gain less than it over the best cost so far. None = the species'
    # (1e-2 sweet pepper, 3e-3 strawberry; 3e-3 took 30 % fewer iterations than 1e-3 at equal
    # accuracy, 1e-2 another 6-9 % of the pepper's time).
    relative_decrease_tolerance: float | None = None
    # A fit whose completed surface was mostly unseen (observed fraction below this: the share of
    # mesh vertices within 4 mm of a cleaned point) is refitted from `restart_rotations` starts
    # (upright and tilted by `hypothesis_tilt_deg` all around), and the lowest-cost plausible
    # fit is kept: with a third of a strawberry seen, poses 20-50 degrees apart fit alike and
    # one start often ends in the wrong one. None = the species' (0.4 strawberry, 0 = never
    # for sweet pepper).
    restart_below_coverage: float | None = None
    restart_rotations: int = 5
    # A result is reported IMPLAUSIBLE when the share of its mesh that the views contradict
    # exceeds the share of its own points they contradict by more than this
    # (view_agreement.py; 1 = never).
    max_contradicted_excess: float = 0.15


# Named sets of overrides. "paper": the paper's Sec. IV sampling and latent weight (the
# defaults above trade them for speed on a CPU and for our priors' code norms).
PRESETS: dict[str, dict[str, float | int]] = {
    "default": {},
    "paper": {
        "foreground_pixels": 300,
        "background_pixels": 300,
        "ray_samples": 30,
        "latent_weight": 0.0005,
    },
}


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
    # Share of the completed surface (mesh vertices) within 4 mm of an observed point.
    observed_fraction: float = 0.0  # share of the mesh within 4 mm of a point (coverage.py)
    contradicted_fraction: float = 0.0  # share of the mesh the views contradict
    points_contradicted_fraction: float = 0.0  # share of the points they contradict


# Called between LM iterations; raises (DeadlineExceededError / CancelledError) to stop.
StopCheck = Callable[[], None]
