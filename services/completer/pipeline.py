"""Complete one fruit: initialise, fit shape and Sim(3) pose by LM, check, mesh.

`complete` is the completer's single entry point (the gRPC servicer, the CLI and the benchmark
call it). It trusts its input to be well formed (the request codec validates) and raises
FittingError when the data cannot give a fit (e.g. no point cluster survives the clean-up).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from fruitmap.completer import lm, plausibility
from fruitmap.completer.coverage import observed_fraction
from fruitmap.completer.decoding import evaluate_sdf_values
from fruitmap.completer.initialisation import (
    at_submap_density,
    initial_guess,
    mean_shape_extent,
    pose_at,
    tilt_hypotheses,
)
from fruitmap.completer.meshing import check_resolution, mesh_from_sdf
from fruitmap.completer.problem import CompletionProblem
from fruitmap.completer.regulariser import LatentBlock
from fruitmap.completer.rendering import RenderBlock, sample_rays
from fruitmap.completer.residual_block import FitState
from fruitmap.completer.residuals_surface import SurfaceBlock
from fruitmap.completer.types import (
    CompletionInput,
    CompletionParams,
    CompletionResult,
    CompletionStatus,
    StopCheck,
)
from fruitmap.completer.view_agreement import contradicted_fraction
from fruitmap.completer.view_consistency import contradicted_points
from fruitmap.errors import FittingError
from fruitmap.geometry import sim3
from fruitmap.species import species_info

HYPOTHESIS_POINTS = 500


def _decoder_on(prior, device: str):
    import torch

    from fruitmap.torch_device import checked_device

    checked_device(device)
    decoder = prior.decoder
    if next(decoder.parameters()).device != torch.device(device):
        decoder.to(device)
    return decoder


def _surface_blocks(points: np.ndarray, params: CompletionParams, latent_size: int) -> list:
    blocks: list = [
        SurfaceBlock(points, weight=params.surface_weight, huber_m=params.surface_huber_m)
    ]
    if params.use_latent_term:
        blocks.append(LatentBlock(latent_size, weight=params.latent_weight))
    return blocks


def _admissible_region(decoder, guess, prior, bounds: plausibility.PlausibilityBounds):
    """States the solver may visit: scale within the plausible range widened by 25 %, centre
    within 0.75 R s of the initial centre, and a latent whose shape still contains a quarter of
    64 points inside the mean shape (it has not collapsed). Without these a points-only fit of a
    shell seen from one side can run away (scale -> large, the surface flattening onto the
    points), and a weak prior can step to a latent without any surface."""
    low, high = bounds.scale_range
    scale0, _, _ = sim3.split(guess.T_world_object)
    centre0 = guess.T_world_object[:3, 3]
    reach = 0.75 * prior.radius_bound_m * scale0
    probes = mean_shape_extent(prior).inside_points

    def admissible(state: FitState) -> bool:
        T_world_object = sim3.inverse(state.T_object_world)
        scale = float(np.linalg.det(T_world_object[:3, :3])) ** (1.0 / 3.0)
        moved = float(np.linalg.norm(T_world_object[:3, 3] - centre0))
        if not (0.75 * low <= scale <= 1.25 * high and moved <= reach):
            return False
        inside = evaluate_sdf_values(decoder, probes, state.latent) < 0.0
        return bool(inside.mean() >= 0.25)

    return admissible


def _box_start(guess, prior, R_world_object: np.ndarray) -> FitState:
    """Rotation `R_world_object` about the box-based centre, with the box-based scale and the
    mean latent."""
    scale, _, _ = sim3.split(guess.T_world_object)
    mean = mean_shape_extent(prior)
    centre = guess.T_world_object[:3, 3] + scale * mean.centre
    T_world_object = pose_at(centre, scale, R_world_object, mean)
    return FitState(sim3.inverse(T_world_object), guess.latent.copy())


def _rotation_starts(guess, prior, count: int, tilt_deg: float) -> list[FitState]:
    """Upright and `count - 1` tilted box-based starts: those of the hypotheses and restarts."""
    return [
        _box_start(guess, prior, R) for R in tilt_hypotheses(guess.view_direction, count, tilt_deg)
    ]


def _best_hypothesis(
    decoder, guess, prior, points: np.ndarray, params: CompletionParams, stop_check, admissible
) -> FitState:
    """Fit each rotation hypothesis for a few points-only iterations; keep the lowest cost."""
    start = FitState(sim3.inverse(guess.T_world_object), guess.latent.copy())
    count = params.rotation_hypotheses
    if count <= 1 or params.hypothesis_iterations <= 0:
        return start
    # A few hundred points are enough to rank the hypotheses.
    subset = points[:: max(1, len(points) // HYPOTHESIS_POINTS)]
    problem = CompletionProblem(
        decoder, _surface_blocks(subset, params, prior.latent_size), admissible=admissible
    )
    settings = lm.LmSettings(
        initial_damping=params.damping,
        max_iterations=params.hypothesis_iterations,
        huber_start_iteration=0,
    )
    best, best_cost = start, np.inf
    for state in _rotation_starts(guess, prior, count, params.hypothesis_tilt_deg):
        result = lm.solve(problem, state, settings, stop_check)
        if result.cost < best_cost:
            best, best_cost = result.state, result.cost
    # Only the rotation is taken from the short fit; centre, scale and latent restart from the
    # box-based guess so that the full fit starts from the same place for every hypothesis.
    _, R_best, _ = sim3.split(sim3.inverse(best.T_object_world))
    return _box_start(guess, prior, R_best)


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
    true pose in a diagnostic). The point clean-up, the admissible region and the refit from
    the hanging pose are unchanged.
    """
    # The solver's matrices are small (a few thousand rows x 39): a multi-threaded BLAS only
    # adds synchronisation, which on a busy 2-core machine cost up to 100x (measured: 8000 x 39
    # normal equations 360 ms with OpenBLAS threads vs 3 ms with one). The decoder's torch
    # threads are not affected (torch does not use numpy's OpenBLAS).
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _complete(
            inp, prior, stop_check=stop_check, device=device, start=start_T_world_object
        )


def resolved_params(species: str, params: CompletionParams) -> CompletionParams:
    """`params` with every field the request left unset (None) set to the species' default."""
    defaults = species_info(species).completer_defaults
    unset = {name: value for name, value in defaults.items() if getattr(params, name) is None}
    return dataclasses.replace(params, **unset)


def _complete(
    inp: CompletionInput,
    prior,
    *,
    stop_check: StopCheck | None,
    device: str,
    start: np.ndarray | None = None,
) -> CompletionResult:
    t_start = time.perf_counter()
    info = species_info(inp.species)
    params = resolved_params(inp.species, inp.params)
    decoder = _decoder_on(prior, device)
    resolution = params.mesh_resolution_m or info.mesh_resolution_m
    check_resolution(prior.radius_bound_m, resolution)  # before the fit, not after it
    rng = np.random.default_rng(params.seed)
    uses_views = bool(inp.views) and (params.use_depth_term or params.use_mask_term)
    if not (params.use_surface_term or params.use_latent_term or uses_views):
        raise FittingError(
            "every loss term is switched off (or only rendering terms without views)",
            reason="NO_TERMS",
        )

    # 1. Initialisation: cleaned points, box-based pose, mean latent, rotation hypotheses.
    bounds = plausibility.bounds_for(info.height_range_m, mean_shape_extent(prior).height_m)
    guess, points_contradicted = _initial_guess(inp, prior, params, bounds, rng)
    points = guess.points_world
    if len(points) > params.surface_points:
        points = points[rng.choice(len(points), params.surface_points, replace=False)]
    admissible = _admissible_region(decoder, guess, prior, bounds)
    if start is None:
        state = _best_hypothesis(decoder, guess, prior, points, params, stop_check, admissible)
    else:
        state = FitState(sim3.inverse(np.asarray(start, dtype=np.float64)), guess.latent.copy())
    t_initialised = time.perf_counter()

    # 2. Joint optimisation of pose and latent (paper Sec. III-C).
    blocks: list = []
    if params.use_surface_term:
        blocks.append(
            SurfaceBlock(points, weight=params.surface_weight, huber_m=params.surface_huber_m)
        )
    render_block = None
    if inp.views and (params.use_depth_term or params.use_mask_term):
        rays = sample_rays(
            inp.views,
            foreground_pixels=params.foreground_pixels,
            background_pixels=params.background_pixels,
            padding_px=params.background_padding_px,
            rng=rng,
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
                # Beyond 1.3 x the mean shape's radius the SDF is > 1 cm = 10 sigma for any
                # plausible latent: free space, not worth decoding.
                decode_radius_m=min(prior.radius_bound_m, 1.3 * mean_shape_extent(prior).radius_m),
            )
            render_block.set_sampling(state)
            blocks.append(render_block)
    if params.use_latent_term:
        blocks.append(LatentBlock(prior.latent_size, weight=params.latent_weight))
    problem = CompletionProblem(decoder, blocks, admissible=admissible)
    settings = lm.LmSettings(
        initial_damping=params.damping,
        max_iterations=params.max_iterations,
        huber_start_iteration=params.huber_start_iteration,
        relative_decrease_tolerance=params.relative_decrease_tolerance,
    )
    fit = lm.solve(problem, state, settings, stop_check)
    # 3. An implausible fit from a tilted hypothesis is refitted once from the hanging pose.
    retry_note = ""
    upright = FitState(sim3.inverse(guess.T_world_object), guess.latent.copy())
    first_reasons = plausibility.check(sim3.inverse(fit.state.T_object_world), bounds)
    if first_reasons and not np.allclose(state.T_object_world, upright.T_object_world):
        # A partial cap of points fits a flipped fruit about as well (two of three flipped
        # benchmark strawberries: final costs within 3 %), and the short hypothesis fits can
        # start that flip. On an implausible result, refit once from the hanging pose (the
        # reference's initialisation) and keep the refit if it is plausible.
        retry = lm.solve(problem, upright, settings, stop_check)  # solve re-places the rays
        if not plausibility.check(sim3.inverse(retry.state.T_object_world), bounds):
            fit = retry
            retry_note = (
                "; refitted from upright after an implausible fit ("
                + "; ".join(first_reasons)
                + ")"
            )
    t_optimised = time.perf_counter()
    if stop_check is not None:
        stop_check()  # the mesh costs about one more iteration: not for a request already gone

    # 4. The mesh in the world frame, and how much of it the points cover.
    vertices_world, faces = _world_mesh(decoder, fit.state, prior, resolution)
    coverage = observed_fraction(vertices_world, guess.points_world)
    t_meshed = time.perf_counter()

    # 5. A mostly unseen fruit: refit from several rotations, keep the lowest-cost plausible
    # fit (docs/completer.md, "Restarts of mostly unseen fruits"). Not for a given start pose.
    restart_s, restart_note = 0.0, ""
    if start is None and params.restart_rotations > 0 and coverage < params.restart_below_coverage:
        t_restart = time.perf_counter()
        starts = _rotation_starts(
            guess, prior, params.restart_rotations, params.hypothesis_tilt_deg
        )
        candidates = [fit] + [lm.solve(problem, state, settings, stop_check) for state in starts]
        kept = _lowest_cost_plausible(candidates, bounds)
        restart_note = (
            f"; observed fraction {coverage:.2f} < {params.restart_below_coverage:g}: refitted "
            f"from {len(starts)} rotations, kept "
            + ("the first fit" if kept == 0 else f"rotation {kept - 1} (0 = upright)")
        )
        if kept != 0:
            fit = candidates[kept]
            if stop_check is not None:
                stop_check()
            vertices_world, faces = _world_mesh(decoder, fit.state, prior, resolution)
            coverage = observed_fraction(vertices_world, guess.points_world)
        restart_s = time.perf_counter() - t_restart

    # 6. Plausibility of the kept fit, reported as the status: its pose, and whether the views
    # rule out more of its surface than of its own points (a shape the prior could not bend to
    # the fruit; pose errors raise both shares alike).
    t_check = time.perf_counter()
    contradicted = contradicted_fraction(vertices_world, inp.views)
    t_end = time.perf_counter()
    T_world_object = sim3.inverse(fit.state.T_object_world)
    scale, _, _ = sim3.split(T_world_object)
    reasons = plausibility.check(T_world_object, bounds)
    if contradicted - points_contradicted > params.max_contradicted_excess:
        reasons.append(
            f"the views rule out {100 * contradicted:.0f} % of the completed surface against "
            f"{100 * points_contradicted:.0f} % of the points (more than "
            f"{100 * params.max_contradicted_excess:g} points more): the shape does not fit what "
            "was seen"
        )
    if reasons:
        status = CompletionStatus.IMPLAUSIBLE
    elif fit.status.converged:
        status = CompletionStatus.CONVERGED
    else:
        status = CompletionStatus.MAX_ITERATIONS
    message = f"LM {fit.status.value} after {fit.iterations} iterations{retry_note}{restart_note}"
    if reasons:
        message += "; implausible: " + "; ".join(reasons)
    optimise_s = t_optimised - t_initialised + restart_s  # the restarts' meshing included
    return CompletionResult(
        species=inp.species,
        T_world_object=T_world_object,
        scale=float(scale),
        latent=np.asarray(fit.state.latent, dtype=np.float64),
        vertices_world=vertices_world,
        faces=faces,
        status=status,
        status_message=message,
        iterations=fit.iterations,
        converged=fit.status.converged,
        term_costs=fit.term_costs,
        cost_history=fit.cost_history,
        timings={
            "total_s": t_end - t_start,
            "initialise_s": t_initialised - t_start,
            "optimise_s": optimise_s,
            # The mesh and its check against the views (the restarts' meshes are optimise_s).
            "mesh_s": t_meshed - t_optimised + t_end - t_check,
            "per_iteration_s": (t_optimised - t_initialised) / max(fit.iterations, 1),
        },
        observed_fraction=coverage,
        contradicted_fraction=contradicted,
        points_contradicted_fraction=points_contradicted,
    )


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


def rotation_start_poses(inp: CompletionInput, prior, count: int) -> list[np.ndarray]:
    """T_world_object of the `count` rotation starts that the completion of `inp` would use
    (hypotheses and restarts), for diagnostics that fit from each of them."""
    info = species_info(inp.species)
    params = resolved_params(inp.species, inp.params)
    bounds = plausibility.bounds_for(info.height_range_m, mean_shape_extent(prior).height_m)
    guess, _ = _initial_guess(inp, prior, params, bounds, np.random.default_rng(params.seed))
    starts = _rotation_starts(guess, prior, count, params.hypothesis_tilt_deg)
    return [sim3.inverse(state.T_object_world) for state in starts]


def _world_mesh(decoder, state: FitState, prior, resolution_m: float):
    """(vertices (V, 3) float32 in the world, faces (F, 3) int32) of a fitted state."""
    mesh = mesh_from_sdf(
        decoder,
        state.latent,
        radius_m=prior.radius_bound_m,
        clamp_m=prior.clamp_distance_m,
        resolution_m=resolution_m,
    )
    T_world_object = sim3.inverse(state.T_object_world)
    vertices_world = sim3.act(T_world_object, np.asarray(mesh.vertices)).astype(np.float32)
    return vertices_world, np.asarray(mesh.faces, dtype=np.int32)


def _lowest_cost_plausible(fits: list, bounds: plausibility.PlausibilityBounds) -> int:
    """Index of the lowest-cost fit among the plausible ones (among all if none is)."""
    plausible = [
        i
        for i, fit in enumerate(fits)
        if not plausibility.check(sim3.inverse(fit.state.T_object_world), bounds)
    ]
    return min(plausible or range(len(fits)), key=lambda i: fits[i].cost)
