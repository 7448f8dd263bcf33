"""Recovery of a known shape and pose from clean synthetic views, and the pipeline's unhappy paths.

The true shape is the shipped sweet-pepper prior's mean shape (decoded from its mean training
code, so the prior represents it exactly and the paper's regulariser ||z||^2 barely penalises
it); views are ray cast with Open3D at a known tilted Sim(3) pose.

(With a single training code instead, norm ~0.5, the regulariser at the paper's weight 0.0005
costs more than all data terms together, so the fit prefers a code nearer the mean and puts the
size into the scale: measured scale 0.86 for a true 1.05, chamfer 1.8 mm, F-score 0.98, +z error
8-10 deg. The shipped w_r is per species: docs/decisions/010-latent-weight-per-species.md.)
"""

from __future__ import annotations

import numpy as np
import pytest
from completer_support import look_at_camera

from fruitmap.completer import plausibility
from fruitmap.completer.meshing import mesh_from_sdf
from fruitmap.completer.pipeline import complete
from fruitmap.completer.types import (
    CompletionInput,
    CompletionParams,
    CompletionStatus,
    ViewObservation,
)
from fruitmap.errors import CancelledError, FittingError
from fruitmap.evaluation import metrics
from fruitmap.geometry import sim3, so3
from fruitmap.geometry.camera import back_project, pixel_directions
from fruitmap.priors.prior import load_prior

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

WIDTH, HEIGHT, FOCAL = 320, 240, 380.0


@pytest.fixture(scope="module")
def prior():
    return load_prior("sweet_pepper")


def _render(mesh_world, T_world_camera: np.ndarray) -> ViewObservation:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh_world.vertices, np.float32)),
        o3d.core.Tensor(np.asarray(mesh_world.faces, np.uint32)),
    )
    K = np.array([[FOCAL, 0, WIDTH / 2], [0, FOCAL, HEIGHT / 2], [0, 0, 1.0]])
    u, v = np.meshgrid(np.arange(WIDTH), np.arange(HEIGHT))
    rays_camera = pixel_directions(K, u, v)
    directions = rays_camera.reshape(-1, 3) @ T_world_camera[:3, :3].T
    origins = np.broadcast_to(T_world_camera[:3, 3], directions.shape)
    hits = scene.cast_rays(o3d.core.Tensor(np.hstack([origins, directions]).astype(np.float32)))
    t = hits["t_hit"].numpy().reshape(HEIGHT, WIDTH)
    mask = np.isfinite(t)
    return ViewObservation(K, T_world_camera, np.where(mask, t, 0.0).astype(np.float32), mask)


def _back_project(view: ViewObservation) -> np.ndarray:
    return back_project(view.K, view.T_world_camera, view.depth_m, view.mask)


@pytest.fixture(scope="module")
def scene(prior):
    latent = np.asarray(prior.latent_mean, dtype=np.float64)
    mesh = mesh_from_sdf(
        prior.decoder,
        latent,
        radius_m=prior.radius_bound_m,
        clamp_m=prior.clamp_distance_m,
        resolution_m=0.003,
    )
    tilt = so3.exp(np.radians(25.0) * np.array([np.cos(0.7), np.sin(0.7), 0.0]))
    T_world_object = sim3.from_parts(1.05, tilt @ so3.exp([0.0, 0.0, 0.8]), [0.1, 0.0, 1.0])
    mesh_world = mesh.copy()
    mesh_world.apply_transform(T_world_object)
    centre = T_world_object[:3, 3]
    views = []
    for azimuth in np.radians([-125.0, -90.0, -55.0]):
        eye = centre + 0.45 * np.array([np.cos(azimuth), np.sin(azimuth), 0.15])
        views.append(_render(mesh_world, look_at_camera(eye, centre)))
    points = np.vstack([_back_project(view) for view in views])
    points = points[np.random.default_rng(0).choice(len(points), 4000, replace=False)]
    return T_world_object, mesh_world, points, views


def _params(**changes) -> CompletionParams:
    # Fewer rays and a coarser mesh than the defaults keep the test fast; the method is the same.
    base = dict(
        foreground_pixels=100,
        background_pixels=100,
        mesh_resolution_m=0.004,
        rotation_hypotheses=3,
    )
    return CompletionParams(**{**base, **changes})


def test_recovers_known_shape_and_pose_from_clean_views(prior, scene) -> None:
    T_world_object, mesh_world, points, views = scene
    result = complete(CompletionInput("sweet_pepper", points, views, _params()), prior)
    # Over fit seeds 0-9 (studies/completion_test_margins.py's method): 4-13 of 50 iterations,
    # 0.1-2.8 deg, 0.4-2.0 mm, scale 0.95-0.97 of the truth, chamfer 1.45-1.73 mm, F-score 1.0.
    # The bounds leave room for what another machine's rounding can change.
    assert result.status is CompletionStatus.CONVERGED, result.status_message
    assert metrics.rotation_error_deg(result.T_world_object, T_world_object) < 5.0
    assert metrics.translation_error_mm(result.T_world_object, T_world_object) < 3.5
    assert abs(result.scale / 1.05 - 1.0) < 0.1
    shape = metrics.shape_metrics((result.vertices_world, result.faces), mesh_world, n_points=4000)
    assert shape["chamfer_mm"] < 2.5
    assert shape["fscore"] > 0.97
    assert result.cost_history[-1] < result.cost_history[0]
    assert set(result.term_costs) == {"surface", "depth", "mask", "latent"}
    assert result.T_world_object[3].tolist() == [0.0, 0.0, 0.0, 1.0]
    assert abs(result.scale - sim3.split(result.T_world_object)[0]) < 1e-9


def test_a_given_start_pose_replaces_the_hypotheses(prior, scene) -> None:
    """With no LM iteration allowed, the result is exactly the start pose (mean latent)."""
    T_world_object, _, points, views = scene
    start = sim3.from_parts(1.0, so3.exp([0.0, 0.3, 0.0]), T_world_object[:3, 3] + 0.004)
    result = complete(
        # 0 iterations is below the API's range (model_copy does not validate): in-process only.
        CompletionInput(
            "sweet_pepper", points, views, _params().model_copy(update={"max_iterations": 0})
        ),
        prior,
        start_T_world_object=start,
    )
    assert result.iterations == 0
    np.testing.assert_allclose(result.T_world_object, start, atol=1e-12)
    np.testing.assert_allclose(result.latent, prior.latent_mean, atol=1e-12)


def test_points_only_completion_without_views(prior, scene) -> None:
    T_world_object, _, points, _ = scene
    result = complete(CompletionInput("sweet_pepper", points, [], _params()), prior)
    assert set(result.term_costs) == {"surface", "latent"}
    assert metrics.translation_error_mm(result.T_world_object, T_world_object) < 10.0


def test_stop_check_aborts_the_fit(prior, scene) -> None:
    _, _, points, views = scene
    calls = []

    def stop_check() -> None:
        calls.append(1)
        if len(calls) > 4:
            raise CancelledError("client went away", reason="CANCELLED")

    with pytest.raises(CancelledError):
        complete(
            CompletionInput("sweet_pepper", points, views, _params()), prior, stop_check=stop_check
        )


def test_scattered_points_raise_a_fitting_error(prior) -> None:
    rng = np.random.default_rng(1)
    points = rng.uniform(-1.0, 1.0, size=(50, 3))  # no two points within 1 cm: no cluster
    with pytest.raises(FittingError) as error:
        complete(CompletionInput("sweet_pepper", points, [], _params()), prior)
    assert error.value.reason == "NO_CLUSTER"


def test_all_terms_off_is_a_fitting_error(prior, scene) -> None:
    _, _, points, views = scene
    params = _params(
        use_surface_term=False, use_depth_term=False, use_mask_term=False, use_latent_term=False
    )
    with pytest.raises(FittingError):
        complete(CompletionInput("sweet_pepper", points, views, params), prior)


def test_plausibility_reports_scale_and_tilt() -> None:
    bounds = plausibility.PlausibilityBounds(scale_range=(0.5, 1.5), max_tilt_deg=60.0)
    upright = sim3.from_parts(1.0, np.eye(3), [0, 0, 1])
    assert plausibility.check(upright, bounds) == []
    lying = sim3.from_parts(1.0, so3.exp([np.radians(80.0), 0, 0]), [0, 0, 1])
    assert "tilt" in plausibility.check(lying, bounds)[0]
    huge = sim3.from_parts(2.0, np.eye(3), [0, 0, 1])
    assert "scale" in plausibility.check(huge, bounds)[0]


def test_implausible_fit_is_refitted_from_upright(prior, scene, monkeypatch) -> None:
    """A hypothesis stage that starts the fit upside down gives an implausible fit; the
    pipeline refits once from the hanging pose and returns that plausible result."""
    import fruitmap.completer.pipeline as pipeline

    T_world_object, _, points, views = scene
    upside_down = so3.exp(np.radians(170.0) * np.array([1.0, 0.0, 0.0]))
    monkeypatch.setattr(pipeline, "tilt_hypotheses", lambda *_: [upside_down, upside_down])
    result = complete(CompletionInput("sweet_pepper", points, views, _params()), prior)
    assert "refitted from upright after an implausible fit" in result.status_message
    assert result.status is CompletionStatus.CONVERGED, result.status_message
    assert metrics.rotation_error_deg(result.T_world_object, T_world_object) < 5.0  # 0.3-3.1
