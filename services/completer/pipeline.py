"""Complete one fruit: initialise, fit shape and Sim(3) pose by LM, restart, mesh, check.

`complete` is the completer's single entry point (the gRPC servicer, the CLI and the benchmark
call it). It trusts its input to be well formed (the request codec validates) and raises
FittingError when the data cannot give a fit (e.g. no point cluster survives the clean-up).
The steps follow the paper's Sec. III-C; docs/completer.md describes each.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np

from fruitmap.completer import lm, lockstep, plausibility, refit_join
from fruitmap.completer.coverage import observed_fraction
from fruitmap.completer.decoder_work import counting
from fruitmap.completer.decoding import evaluate_sdf_values
from fruitmap.completer.initialisation import (
    InitialGuess,
    at_submap_density,
    initial_guess,
    mean_shape_extent,
    pose_at,
    tilt_hypotheses,
)
from fruitmap.completer.meshing import check_resolution, mesh_from_sdf
from fruitmap.completer.pose_spread import pose_spread
from fruitmap.completer.problem import CompletionProblem
from fruitmap.completer.regulariser import LatentBlock
from fruitmap.completer.rendering import RenderBlock, sample_rays
from fruitmap.completer.residual_block import FitState
from fruitmap.completer.residuals_surface import SurfaceBlock
from fruitmap.completer.size_spread import COARSE_FACTOR, RestartFits, diameter_range
from fruitmap.completer.types import (
    CompletionInput,
    CompletionParams,
    CompletionResult,
    CompletionStatus,
    StopCheck,
)
from fruitmap.completer.view_agreement import contradicted_fraction
from fruitmap.completer.view_consistency import contradicted_points
from fruitmap.errors import FittingError, ResourceExhaustedError
from fruitmap.geometry import sim3
from fruitmap.geometry.fruit_size import FruitSize, equatorial_diameter, fruit_size
from fruitmap.priors.prior import definition_of
from fruitmap.species import species_info
from fruitmap.view_crops import cropped_around, cropped_for_completion

# A few hundred points are enough to rank the rotation hypotheses.
HYPOTHESIS_POINTS = 500
# The admissible region of the solver (decision 017): scale within the plausible range widened
# by the species' admissible_scale_factors (fruitmap.species_definition; 0.75, 1.25), centre
# within ADMISSIBLE_REACH x R s of the initial centre, and at least ADMISSIBLE_INSIDE of the
# probe points inside the mean shape still inside the shape. Without it a points-only fit of a
# shell seen from one side can run away (scale -> large, the surface flattening onto the
# points), and a weak prior can step to a latent without any surface.
ADMISSIBLE_REACH = 0.75
ADMISSIBLE_INSIDE = 0.25
# The fits from several starts (hypotheses, restarts) run in lock-step, their decoder calls
# shared (lockstep.py); False runs them one by one (the same results up to float rounding).
LOCKSTEP_FITS = True
# Beyond this many mean-shape radii the SDF is > 1 cm = 10 sigma for any plausible latent: free
# space, not worth decoding along a ray.
DECODE_RADIUS_FACTOR = 1.3


def complete(
    inp: CompletionInput,
    prior,
    *,
    stop_check: StopCheck | None = None,
    device: str = "cpu",
    start_T_world_object: np.ndarray | None = None,
) -> CompletionResult:
    """Shape, Sim(3) pose and mesh of one fruit from its submap points and views.

    `start_T_world_object` (optional) replaces the rotation hypotheses: the joint fit starts
    from that pose with the mean latent (e.g. a pose known from an earlier completion, or the
    true pose in a diagnostic), and is not restarted. The point clean-up, the admissible region
    and the refit from the hanging pose are unchanged.
    """
    # The solver's matrices are small (a few thousand rows x 39): a multi-threaded BLAS only
    # adds synchronisation, which on a busy 2-core machine cost up to 100x (decision 020). The
    # decoder's torch threads are not affected (torch does not use numpy's OpenBLAS).
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"), counting() as work:
        result = _complete(
            inp, prior, stop_check=stop_check, device=device, start=start_T_world_object
        )
    result.decoder_work = work
    return result


def resolved_params(
    species: str, params: CompletionParams, definition: Any = None
) -> CompletionParams:
    """The parameters a completion of `species` uses: the fields `params` sets, over the
    species' own settings (`definition`'s, default the shipped one), over the defaults."""
    # Both sides were validated when they were made; a copy keeps what a diagnostic may set
    # in-process below the API's range (e.g. max_iterations=0 in the tests).
    defaults = (definition or species_info(species)).completer_defaults
    return defaults.model_copy(update=params.overrides())


def rotation_start_poses(inp: CompletionInput, prior, count: int) -> list[np.ndarray]:
    """T_world_object of the `count` rotation starts that the completion of `inp` would use
    (hypotheses and restarts), for diagnostics that fit from each of them."""
    fruit = _Fruit.of(inp, prior, device=None)
    inp = _cropped(inp, fruit.params)
    guess, _ = _initial_guess(inp, prior, fruit.params, fruit.bounds, fruit.rng)
    starts = _rotation_starts(guess, prior, count, fruit.params.hypothesis_tilt_deg)
    return [state.T_world_object for state in starts]


class StepTimer:
    """Wall time per named step since the timer was made; a step may run several times."""

    def __init__(self) -> None:
        self._started = time.perf_counter()
        self.seconds: dict[str, float] = {}

    @contextmanager
    def step(self, name: str) -> Iterator[None]:
        started = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - started

    def total_s(self) -> float:
        return time.perf_counter() - self._started


@dataclass
class _Fruit:
    """What one completion works with: the species, the prior and its decoder on the device,
    the resolved parameters and the seeded random draws."""

    species: str
    prior: Any
    decoder: Any
    params: CompletionParams
    rng: np.random.Generator
    definition: Any  # fruitmap.species_definition.SpeciesDefinition, the prior's

    @classmethod
    def of(cls, inp: CompletionInput, prior, device: str | None) -> _Fruit:
        """The completion of `inp` with `prior`, its decoder moved to `device` (None: left)."""
        definition = definition_of(prior)
        params = resolved_params(inp.species, inp.params, definition)
        decoder = prior.decoder if device is None else _decoder_on(prior, device)
        rng = np.random.default_rng(params.seed)
        return cls(inp.species, prior, decoder, params, rng, definition)

    @cached_property
    def bounds(self) -> plausibility.PlausibilityBounds:
        """The species' plausible scale and tilt under this prior (decision 017)."""
        return plausibility.bounds_for(
            self.definition.height_range_m,
            mean_shape_extent(self.prior).height_m,
            scale_factors=self.definition.plausible_scale_factors,
            admissible_scale_factors=self.definition.admissible_scale_factors,
            max_tilt_deg=self.definition.max_tilt_deg,
        )


@dataclass
class _Start:
    """The initialisation: cleaned points and box-based guess, the surface term's points, the
    share of the points the views contradict, the admissible region and the start state."""

    guess: InitialGuess
    surface_points: np.ndarray
    points_contradicted: float
    admissible: Callable[[FitState], bool]
    state: FitState


@dataclass
class _Mesh:
    """The completed surface in the world and the share of it the points cover."""

    vertices_world: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32
    observed_fraction: float


@dataclass
class _Solver:
    """The joint problem of one completion with its LM settings: fits from any start."""

    problem: CompletionProblem
    settings: lm.LmSettings
    stop_check: StopCheck | None

    def fit(self, state: FitState) -> lm.LmResult:
        """The joint fit from `state`, its rays placed around it (not where the last fit left
        them, so that no fit depends on the ones before it)."""
        self.problem.place_samples(state)
        return lm.solve(self.problem, state, self.settings, self.stop_check)

    def fit_all(
        self, states: list[FitState], stop_when: Callable[[FitState, float], bool] | None = None
    ) -> list[lm.LmResult]:
        """`fit` from each state; in lock-step, decoded together (lockstep.py); each fit ends
        early once `stop_when(state, cost)` holds (lm.solve_steps)."""
        return _fit_all(self.problem, states, self.settings, self.stop_check, stop_when)


def _fit_all(
    problem,
    states: list[FitState],
    settings,
    stop_check,
    stop_when: Callable[[FitState, float], bool] | None = None,
) -> list[lm.LmResult]:
    """One fit of `problem` from each state, each with its rays placed around its start."""
    if not LOCKSTEP_FITS or len(states) <= 1:
        results = []
        for state in states:
            problem.place_samples(state)
            results.append(lm.solve(problem, state, settings, stop_check, stop_when))
        return results
    problems = lockstep.copies(problem, len(states))
    for copied, state in zip(problems, states, strict=True):
        copied.place_samples(state)
    return lockstep.solve_together(problems, states, settings, stop_check, stop_when)


def _cropped(inp: CompletionInput, params: CompletionParams) -> CompletionInput:
    """`inp` with every view cropped to its padded mask box (fruitmap.view_crops)."""
    padding = params.background_padding_px
    return replace(inp, views=[cropped_for_completion(view, padding) for view in inp.views])


def _complete(
    inp: CompletionInput,
    prior,
    *,
    stop_check: StopCheck | None,
    device: str,
    start: np.ndarray | None = None,
) -> CompletionResult:
    timer = StepTimer()
    with timer.step("initialise"):
        fruit = _Fruit.of(inp, prior, device)
        # Crop first, so a full frame costs what its crop costs (fruitmap.view_crops); the
        # final check of the mesh against the views looks as far as the mesh reaches.
        given_views = inp.views
        inp = _cropped(inp, fruit.params)
        initial = _initialise(inp, fruit, start, stop_check)
    with timer.step("fit"):
        solver = _joint_solver(inp, fruit, initial, stop_check)
        fit, refit_note = _fit(solver, initial, fruit.bounds)
    with timer.step("mesh"):
        if stop_check is not None:
            stop_check()  # the mesh costs about one more iteration: not for a request gone
        mesh = _mesh(fruit, fit.state, initial.guess)
    with timer.step("restarts"):
        restarts_allowed = start is None
        fit, mesh, restart_note, restarts = _restart(
            solver, fit, mesh, fruit, initial, restarts_allowed
        )
    with timer.step("check"):
        padding = fruit.params.background_padding_px
        vertices = mesh.vertices_world
        check_views = [cropped_around(view, vertices, padding) for view in given_views]
        contradicted = contradicted_fraction(vertices, check_views)
    with timer.step("size"):
        size = _size(fruit, fit, mesh, restarts, stop_check)
    spread = pose_spread(restarts, fruit.params.max_axis_spread_deg)
    spread_note = ""
    if spread is not None and not spread.axis_determined:
        spread_note = (
            f"; axis undetermined: {spread.fits} fits from different rotations explain the data "
            f"about equally well with axes up to {spread.axis_spread_deg:.0f} deg apart"
        )
    status, message = _status(
        fit,
        fruit,
        contradicted,
        initial.points_contradicted,
        refit_note + restart_note + spread_note,
    )
    result = _result(inp, fit, mesh, status, message, timer, contradicted, initial, size)
    return replace(result, pose_spread=spread)


def _result(
    inp, fit, mesh: _Mesh, status, message: str, timer: StepTimer, contradicted, initial, size
):
    seconds = timer.seconds
    T_world_object = fit.state.T_world_object
    scale, _, _ = sim3.split(T_world_object)
    return CompletionResult(
        species=inp.species,
        T_world_object=T_world_object,
        scale=float(scale),
        latent=np.asarray(fit.state.latent, dtype=np.float64),
        vertices_world=mesh.vertices_world,
        faces=mesh.faces,
        status=status,
        status_message=message,
        iterations=fit.iterations,
        converged=fit.status.converged,
        term_costs=fit.term_costs,
        cost_history=fit.cost_history,
        timings={
            "total_s": timer.total_s(),
            "initialise_s": seconds["initialise"],
            "optimise_s": seconds["fit"] + seconds["restarts"],  # the restarts' meshes included
            "mesh_s": seconds["mesh"] + seconds["check"] + seconds["size"],
            "per_iteration_s": seconds["fit"] / max(fit.iterations, 1),
            "size_s": seconds["size"],  # the size, with the alternatives' coarse meshes
        },
        observed_fraction=mesh.observed_fraction,
        contradicted_fraction=contradicted,
        points_contradicted_fraction=initial.points_contradicted,
        size=size,
    )


# ---------------------------------------------------------------- initialise


def _decoder_on(prior, device: str):
    import torch

    from fruitmap.torch_device import checked_device

    checked_device(device)
    decoder = prior.decoder
    if next(decoder.parameters()).device != torch.device(device):
        decoder.to(device)
    return decoder


def _initialise(inp: CompletionInput, fruit: _Fruit, start, stop_check) -> _Start:
    """The cleaned points, the box-based guess and the rotation the joint fit starts from."""
    params = fruit.params
    check_resolution(fruit.prior.radius_bound_m, params.mesh_resolution_m)  # before the fit
    uses_views = bool(inp.views) and (params.use_depth_term or params.use_mask_term)
    if not (params.use_surface_term or params.use_latent_term or uses_views):
        raise FittingError(
            "every loss term is switched off (or only rendering terms without views)",
            reason="NO_TERMS",
        )
    guess, points_contradicted = _initial_guess(inp, fruit.prior, params, fruit.bounds, fruit.rng)
    points = _surface_points(guess.points_world, params.surface_points, fruit.rng)
    admissible = _admissible_region(fruit.decoder, guess, fruit.prior, fruit.bounds)
    if start is None:
        state = _best_hypothesis(fruit, guess, points, admissible, stop_check)
    else:
        state = FitState.at(start, guess.latent.copy())
    return _Start(guess, points, points_contradicted, admissible, state)


def _initial_guess(inp: CompletionInput, prior, params: CompletionParams, bounds, rng):
    """The 3 mm average, the view-consistency clean-up and the box-based initial guess, and the
    share of the averaged points that the views contradict (view_agreement.py)."""
    cameras = np.array([np.asarray(v.T_world_camera)[:3, 3] for v in inp.views]).reshape(-1, 3)
    points_world = at_submap_density(np.asarray(inp.points_world, dtype=np.float64), rng)
    points_contradicted = 0.0
    if inp.views:
        contradicted = contradicted_points(points_world, inp.views)
        points_contradicted = float(np.mean(contradicted))
        # Only a clean-up: if the views contradicted nearly everything (e.g. poses that do not
        # match the points), the points are kept as they are.
        enough_left = np.count_nonzero(~contradicted) >= max(10, len(points_world) // 2)
        if params.view_consistency and enough_left:
            points_world = points_world[~contradicted]
    guess = initial_guess(
        points_world,
        cameras,
        prior,
        cluster_eps_m=params.cluster_eps_m,
        scale_range=bounds.scale_range,
    )
    return guess, points_contradicted


def _surface_points(points: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """At most `count` of the cleaned points, drawn at random: the surface term's P_S."""
    if len(points) > count:
        points = points[rng.choice(len(points), count, replace=False)]
    return points


def _admissible_region(decoder, guess: InitialGuess, prior, bounds):
    """The states the solver may visit (the region of ADMISSIBLE_* above)."""
    low, high = bounds.scale_range
    widen_low, widen_high = bounds.admissible_scale_factors
    scale0, _, _ = sim3.split(guess.T_world_object)
    centre0 = guess.T_world_object[:3, 3]
    reach = ADMISSIBLE_REACH * prior.radius_bound_m * scale0
    probes = mean_shape_extent(prior).inside_points

    def admissible(state: FitState) -> bool:
        T_world_object = state.T_world_object
        scale = float(np.linalg.det(T_world_object[:3, :3])) ** (1.0 / 3.0)
        moved = float(np.linalg.norm(T_world_object[:3, 3] - centre0))
        if not (widen_low * low <= scale <= widen_high * high and moved <= reach):
            return False
        inside = evaluate_sdf_values(decoder, probes, state.latent) < 0.0
        return bool(inside.mean() >= ADMISSIBLE_INSIDE)

    return admissible


def _box_start(guess: InitialGuess, prior, R_world_object: np.ndarray) -> FitState:
    """Rotation `R_world_object` about the box-based centre, with the box-based scale and the
    mean latent."""
    scale, _, _ = sim3.split(guess.T_world_object)
    mean = mean_shape_extent(prior)
    centre = guess.T_world_object[:3, 3] + scale * mean.centre
    return FitState.at(pose_at(centre, scale, R_world_object, mean), guess.latent.copy())


def _rotation_starts(guess: InitialGuess, prior, count: int, tilt_deg: float) -> list[FitState]:
    """Upright and `count - 1` tilted box-based starts: those of the hypotheses and restarts."""
    rotations = tilt_hypotheses(guess.view_direction, count, tilt_deg)
    return [_box_start(guess, prior, R) for R in rotations]


def _best_hypothesis(fruit: _Fruit, guess, points, admissible, stop_check) -> FitState:
    """Fit each rotation hypothesis for a few points-only iterations; start from the rotation
    of the lowest-cost one."""
    params, prior = fruit.params, fruit.prior
    start = FitState.at(guess.T_world_object, guess.latent.copy())
    count = params.rotation_hypotheses
    if count <= 1 or params.hypothesis_iterations <= 0:
        return start
    subset = points[:: max(1, len(points) // HYPOTHESIS_POINTS)]
    blocks = _points_only_blocks(subset, params, prior.latent_size)
    problem = CompletionProblem(fruit.decoder, blocks, admissible=admissible)
    settings = lm.LmSettings(
        initial_damping=params.damping,
        max_iterations=params.hypothesis_iterations,
        huber_start_iteration=0,
    )
    best, best_cost = start, np.inf
    starts = _rotation_starts(guess, prior, count, params.hypothesis_tilt_deg)
    for result in _fit_all(problem, starts, settings, stop_check):
        if result.cost < best_cost:
            best, best_cost = result.state, result.cost
    # Only the rotation is taken from the short fit; centre, scale and latent restart from the
    # box-based guess so that the full fit starts from the same place for every hypothesis.
    _, R_best, _ = sim3.split(best.T_world_object)
    return _box_start(guess, prior, R_best)


def _points_only_blocks(points: np.ndarray, params: CompletionParams, latent_size: int) -> list:
    blocks: list = [
        SurfaceBlock(points, weight=params.surface_weight, huber_m=params.surface_huber_m)
    ]
    if params.use_latent_term:
        blocks.append(LatentBlock(latent_size, weight=params.latent_weight))
    return blocks


# ---------------------------------------------------------------- fit


def _joint_solver(inp: CompletionInput, fruit: _Fruit, initial: _Start, stop_check) -> _Solver:
    """The residual blocks of the paper's loss (surface, depth and mask rendering, latent)."""
    params, prior = fruit.params, fruit.prior
    blocks: list = []
    if params.use_surface_term:
        blocks.append(
            SurfaceBlock(
                initial.surface_points,
                weight=params.surface_weight,
                huber_m=params.surface_huber_m,
            )
        )
    if inp.views and (params.use_depth_term or params.use_mask_term):
        rays = sample_rays(
            inp.views,
            foreground_pixels=params.foreground_pixels,
            background_pixels=params.background_pixels,
            padding_px=params.background_padding_px,
            rng=fruit.rng,
        )
        if len(rays):
            render_block = RenderBlock(
                rays,
                samples_per_ray=params.ray_samples,
                radius_bound_m=prior.radius_bound_m,
                clamp_distance_m=prior.clamp_distance_m,
                surface_noise_m=params.surface_noise_m,
                occlusion_threshold_m=params.occlusion_threshold_m,
                depth_weight=params.depth_weight,
                mask_weight=params.mask_weight,
                depth_huber_m=params.depth_huber_m,
                use_depth=params.use_depth_term,
                use_mask=params.use_mask_term,
                decode_radius_m=min(
                    prior.radius_bound_m, DECODE_RADIUS_FACTOR * mean_shape_extent(prior).radius_m
                ),
            )
            blocks.append(render_block)
    if params.use_latent_term:
        blocks.append(LatentBlock(prior.latent_size, weight=params.latent_weight))
    settings = lm.LmSettings(
        initial_damping=params.damping,
        max_iterations=params.max_iterations,
        huber_start_iteration=params.huber_start_iteration,
        relative_decrease_tolerance=params.relative_decrease_tolerance,
    )
    problem = CompletionProblem(fruit.decoder, blocks, admissible=initial.admissible)
    return _Solver(problem, settings, stop_check)


def _fit(solver: _Solver, initial: _Start, bounds) -> tuple[lm.LmResult, str]:
    """The joint fit from the start state; an implausible fit from a tilted start is refitted
    once from the hanging pose and replaced if that refit is plausible (decision 015)."""
    fit = solver.fit(initial.state)
    upright = FitState.at(initial.guess.T_world_object, initial.guess.latent.copy())
    reasons = plausibility.check(fit.state.T_world_object, bounds)
    if reasons and not np.allclose(initial.state.T_object_world, upright.T_object_world):
        retry = solver.fit(upright)
        if not plausibility.check(retry.state.T_world_object, bounds):
            note = f"; refitted from upright after an implausible fit ({'; '.join(reasons)})"
            return retry, note
    return fit, ""


# ---------------------------------------------------------------- mesh, restart


def _mesh(fruit: _Fruit, state: FitState, guess: InitialGuess) -> _Mesh:
    """Marching cubes of the fitted SDF, moved to the world; its share covered by the points."""
    prior = fruit.prior
    mesh = mesh_from_sdf(
        fruit.decoder,
        state.latent,
        radius_m=prior.radius_bound_m,
        clamp_m=prior.clamp_distance_m,
        resolution_m=fruit.params.mesh_resolution_m,
    )
    vertices_world = sim3.act(state.T_world_object, np.asarray(mesh.vertices)).astype(np.float32)
    faces = np.asarray(mesh.faces, dtype=np.int32)
    return _Mesh(vertices_world, faces, observed_fraction(vertices_world, guess.points_world))


def _restart(
    solver: _Solver, fit: lm.LmResult, mesh: _Mesh, fruit: _Fruit, initial: _Start, allowed: bool
) -> tuple[lm.LmResult, _Mesh, str, RestartFits | None]:
    """A fit whose mesh the points mostly did not cover is refitted from several rotations, and
    the lowest-cost plausible fit is kept and meshed (decision 012); below the spread threshold
    only, the refits measure the pose spread and the first fit is kept (decision 027). Not for
    a given start. Also returns every full fit (None without refits) for the spreads."""
    params, guess = fruit.params, initial.guess
    threshold = params.restart_below_coverage
    restart = mesh.observed_fraction < threshold
    probe = mesh.observed_fraction < params.spread_below_coverage
    if not (allowed and (restart or probe)):
        return fit, mesh, "", None
    starts = _rotation_starts(
        guess, fruit.prior, params.restart_rotations, params.hypothesis_tilt_deg
    )
    # Only measuring the spread (the first fit is kept): a refit that reaches the first fit's
    # pose at about its cost has shown what it can and stops there (refit_join.py).
    join = refit_join.JOIN_REFITS and not restart
    stop_when = refit_join.joins(fit.state, fit.cost) if join else None
    try:
        candidates = [fit, *solver.fit_all(starts, stop_when)]
    except ResourceExhaustedError as error:
        # Only measuring: a request whose answer is already fitted is not failed for it.
        if restart or not _out_of_budget(error):
            raise
        return fit, mesh, "; pose spread not measured: the work budget ran out", None
    first_diameter_m = equatorial_diameter(mesh.vertices_world, fit.state.T_world_object)
    if not restart:
        return fit, mesh, "", RestartFits(candidates, 0, {0: first_diameter_m})
    kept = _lowest_cost_plausible(candidates, fruit.bounds)
    note = (
        f"; observed fraction {mesh.observed_fraction:.2f} < {threshold:g}: refitted "
        f"from {len(starts)} rotations, kept "
        + ("the first fit" if kept == 0 else f"rotation {kept - 1} (0 = upright)")
    )
    restarts = RestartFits(candidates, kept, {0: first_diameter_m})
    if kept == 0:
        return fit, mesh, note, restarts
    if solver.stop_check is not None:
        solver.stop_check()
    kept_fit = candidates[kept]
    kept_mesh = _mesh(fruit, kept_fit.state, guess)
    restarts.fine_diameters_m[kept] = equatorial_diameter(
        kept_mesh.vertices_world, kept_fit.state.T_world_object
    )
    return kept_fit, kept_mesh, note, restarts


def _out_of_budget(error: ResourceExhaustedError) -> bool:
    """The worker's work budget ran out (servicer.py), not some other exhaustion."""
    return error.reason == "WORK_BUDGET_EXCEEDED"


def _lowest_cost_plausible(fits: list, bounds: plausibility.PlausibilityBounds) -> int:
    """Index of the lowest-cost fit among the plausible ones (among all if none is)."""
    plausible = [
        i for i, fit in enumerate(fits) if not plausibility.check(fit.state.T_world_object, bounds)
    ]
    return min(plausible or range(len(fits)), key=lambda i: fits[i].cost)


# ---------------------------------------------------------------- size


def _size(
    fruit: _Fruit, fit: lm.LmResult, mesh: _Mesh, restarts: RestartFits | None, stop_check
) -> FruitSize:
    """The kept mesh's size (fruitmap.geometry.fruit_size), with the species' density where
    its definition has one, and the diameter range over the restarts' fits (size_spread.py)."""
    prior, params = fruit.prior, fruit.params
    # A finer grid than this only costs time; a coarser one no longer resolves a small fruit.
    coarse_m = min(
        COARSE_FACTOR * params.mesh_resolution_m,
        max(params.mesh_resolution_m, prior.radius_bound_m / 10.0),
    )

    def coarse_diameter_m(state) -> float:
        if stop_check is not None:
            stop_check()
        coarse = mesh_from_sdf(
            fruit.decoder,
            state.latent,
            radius_m=prior.radius_bound_m,
            clamp_m=prior.clamp_distance_m,
            resolution_m=coarse_m,
        )
        vertices_world = sim3.act(state.T_world_object, np.asarray(coarse.vertices))
        return equatorial_diameter(vertices_world, state.T_world_object)

    try:
        spread = diameter_range(restarts, fruit.bounds, coarse_diameter_m)
    except ResourceExhaustedError as error:  # the fit is done: report it without a range
        if not _out_of_budget(error):
            raise
        spread = None
    density = fruit.definition.density_kg_m3
    return fruit_size(
        mesh.vertices_world,
        mesh.faces,
        fit.state.T_world_object,
        density_kg_m3=density,
        diameter_range=spread,
    )


# ---------------------------------------------------------------- check


def _status(fit, fruit: _Fruit, contradicted: float, points_contradicted: float, notes: str):
    """The kept fit's status and message: its pose within the species' bounds, and the views
    ruling out no more of its surface than of its own points (decision 016; pose errors raise
    both shares alike)."""
    excess_bound = fruit.params.max_contradicted_excess
    reasons = plausibility.check(fit.state.T_world_object, fruit.bounds)
    if contradicted - points_contradicted > excess_bound:
        reasons.append(
            f"the views rule out {100 * contradicted:.0f} % of the completed surface against "
            f"{100 * points_contradicted:.0f} % of the points (more than "
            f"{100 * excess_bound:g} points more): the shape does not fit what was seen"
        )
    if reasons:
        status = CompletionStatus.IMPLAUSIBLE
    elif fit.status.converged:
        status = CompletionStatus.CONVERGED
    else:
        status = CompletionStatus.MAX_ITERATIONS
    message = f"LM {fit.status.value} after {fit.iterations} iterations{notes}"
    if reasons:
        message += "; implausible: " + "; ".join(reasons)
    return status, message
