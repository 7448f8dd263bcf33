"""CompleterService.Complete through a real in-process server on 127.0.0.1, port 0.

Bad input of every kind gets INVALID_ARGUMENT with its ErrorInfo reason (and the server stays
SERVING), an unknown species NOT_FOUND, a full worker RESOURCE_EXHAUSTED with a retry delay; a
deadline or a cancellation stops the completion and frees the worker; a completion over gRPC
equals the in-process one.
"""

from __future__ import annotations

import threading
import time

import grpc
import numpy as np
import pytest
from completer_fixtures import (
    SPECIES,
    SlowDecoder,
    png_header_only,
    sphere_input,
    train_tiny_prior,
)
from grpc_health.v1 import health_pb2, health_pb2_grpc

from fruitmap.clients.completer_client import CompleterClient
from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.request_codec import (
    MIN_POINTS,
    input_from_request,
    request_from_input,
    result_from_response,
)
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings
from fruitmap.errors import ResourceExhaustedError
from fruitmap.rpc import arrays
from fruitmap.rpc.status import error_info_from, retry_delay_s_from
from fruitmap.v1 import common_pb2, completer_pb2, completer_pb2_grpc

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    return train_tiny_prior(tmp_path_factory.mktemp("prior") / "strawberry.pt")


@pytest.fixture(scope="module")
def slow_decoder(prior):
    return SlowDecoder(prior.decoder)


@pytest.fixture(scope="module")
def served(prior, slow_decoder):
    """(server, servicer, stub, health stub) of a one-slot worker whose decoder can be slowed."""
    import dataclasses

    slow_prior = dataclasses.replace(prior, decoder=slow_decoder)
    settings = CompleterSettings(
        host="127.0.0.1", port=0, max_concurrent_requests=1, grace_s=0.0, torch_threads=2
    )
    server, servicer = build_completer_server(settings, PriorStore({SPECIES: slow_prior}))
    channel = grpc.insecure_channel(f"127.0.0.1:{server.port}")
    stub = completer_pb2_grpc.CompleterServiceStub(channel)
    health = health_pb2_grpc.HealthStub(channel)
    yield server, servicer, stub, health
    channel.close()
    server.stop(0)


def _request(**params) -> completer_pb2.CompleteRequest:
    return request_from_input(sphere_input(**params), request_id="test")


def _assert_serving(served) -> None:
    _, servicer, _, health = served
    response = health.Check(health_pb2.HealthCheckRequest(service=""), timeout=5)
    assert response.status == health_pb2.HealthCheckResponse.SERVING
    assert servicer.active_requests == 0


def _wait_until(predicate, timeout_s: float = 20.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


# ---------------------------------------------------------------- bad input


def _no_points(r):
    r.ClearField("points")


def _few_points(r):
    r.points.CopyFrom(arrays.ndarray_to_proto(np.zeros((MIN_POINTS - 1, 3), np.float32)))


def _nan_point(r):
    points = arrays.ndarray_from_proto(r.points, "points").copy()
    points[3, 1] = np.nan
    r.points.CopyFrom(arrays.ndarray_to_proto(points))


def _inf_point(r):
    points = arrays.ndarray_from_proto(r.points, "points").copy()
    points[0, 0] = np.inf
    r.points.CopyFrom(arrays.ndarray_to_proto(points))


def _int_points(r):
    r.points.CopyFrom(arrays.ndarray_to_proto(np.zeros((100, 3), np.int32)))


def _points_n_by_2(r):
    r.points.CopyFrom(arrays.ndarray_to_proto(np.zeros((100, 2), np.float32)))


def _points_short_bytes(r):
    r.points.data = r.points.data[:-4]


def _mask_other_size(r):
    r.views[1].mask.CopyFrom(arrays.image_to_proto(np.full((40, 64), 255, np.uint8)))


def _intrinsics_other_size(r):
    r.views[0].intrinsics.width = 65


def _scaled_rotation(r):
    matrix = np.array(r.views[0].t_world_camera.matrix).reshape(4, 4)
    matrix[:3, :3] *= 2.0
    r.views[0].t_world_camera.CopyFrom(arrays.se3_to_proto(matrix))


def _reflection(r):
    matrix = np.array(r.views[0].t_world_camera.matrix).reshape(4, 4)
    matrix[:3, 0] *= -1.0
    r.views[0].t_world_camera.CopyFrom(arrays.se3_to_proto(matrix))


def _empty_mask(r):
    r.views[1].mask.CopyFrom(arrays.image_to_proto(np.zeros((64, 64), np.uint8)))


def _mask_without_instance(r):
    r.views[0].instance_id = 7  # the mask holds 0 / 255 only


def _float_mask(r):
    r.views[0].mask.CopyFrom(arrays.image_to_proto(np.ones((64, 64), np.float32), "raw"))


def _zero_depth_scale(r):
    r.views[0].depth_scale = 0.0


def _nan_float_depth(r):
    depth = np.full((64, 64), 0.3, np.float32)
    depth[5, 5] = np.nan
    r.views[0].depth.CopyFrom(arrays.image_to_proto(depth, "raw"))


def _colour_depth(r):
    r.views[0].depth.CopyFrom(arrays.image_to_proto(np.zeros((64, 64, 3), np.uint8)))


def _corrupt_png(r):
    r.views[0].depth.encoded = b"\x89PNG not really"


def _no_intrinsics(r):
    r.views[0].ClearField("intrinsics")


def _zero_focal(r):
    r.views[0].intrinsics.fx = 0.0


def _no_species(r):
    r.species = ""


def _zero_iterations(r):
    r.parameters.max_iterations = 0


def _negative_weight(r):
    r.parameters.depth_weight = -1.0


def _nan_weight(r):
    r.parameters.mask_weight = float("nan")


def _zero_hypotheses(r):
    r.parameters.rotation_hypotheses = 0


def _tolerance_above_half(r):
    r.parameters.relative_decrease_tolerance = 0.9


def _nothing_to_fit(r):
    r.ClearField("views")
    r.parameters.use_surface_term = False


def _too_many_views(r):
    for _ in range(40):
        r.views.add().CopyFrom(r.views[0])


def _tiny_depth_scale(r):
    r.views[0].depth_scale = 1e-300  # > 0, but 0 in float32: every depth would become Inf


def _far_points(r):
    points = arrays.ndarray_from_proto(r.points, "points").astype(np.float64)
    points[7] = [1e300, 0.0, 0.0]
    r.points.CopyFrom(arrays.ndarray_to_proto(points))


def _far_camera(r):
    matrix = np.array(r.views[1].t_world_camera.matrix).reshape(4, 4)
    matrix[0, 3] = 5.4e6  # a UTM northing
    r.views[1].t_world_camera.CopyFrom(arrays.se3_to_proto(matrix))


def _huge_principal_point(r):
    r.views[0].intrinsics.cx = 1e300


def _coverage_above_one(r):
    r.parameters.restart_below_coverage = 1.5


def _negative_contradiction_bound(r):
    r.parameters.max_contradicted_excess = -0.1


def _png_bomb_depth(r):
    # 20000 x 20000 declared: it would decode to 800 MB (a real one of zeros is only 0.78 MB).
    r.views[0].depth.CopyFrom(
        common_pb2.Image(
            encoding=common_pb2.IMAGE_ENCODING_PNG, encoded=png_header_only(20000, 20000)
        )
    )


def _too_many_pixels_in_all(r):
    # Each depth image within the per-image limit, the five views together above the request's.
    big = common_pb2.Image(
        encoding=common_pb2.IMAGE_ENCODING_PNG, encoded=png_header_only(4000, 4000)
    )
    for _ in range(3):
        r.views.add().CopyFrom(r.views[0])
    for view in r.views:
        view.depth.CopyFrom(big)


def _too_many_ray_samples(r):
    r.parameters.foreground_pixels = 100_000


def _mesh_too_fine(r):
    r.parameters.mesh_resolution_m = 0.0003


BAD_INPUTS = [
    (_no_points, "TOO_FEW_POINTS", "points"),
    (_few_points, "TOO_FEW_POINTS", "points"),
    (_nan_point, "NON_FINITE", "points"),
    (_inf_point, "NON_FINITE", "points"),
    (_int_points, "BAD_DTYPE", "points"),
    (_points_n_by_2, "BAD_SHAPE", "points"),
    (_points_short_bytes, "BAD_SHAPE", "points"),
    (_mask_other_size, "SIZE_MISMATCH", "views[1]"),
    (_intrinsics_other_size, "SIZE_MISMATCH", "views[0].intrinsics"),
    (_scaled_rotation, "NOT_A_ROTATION", "views[0].t_world_camera"),
    (_reflection, "NOT_A_ROTATION", "views[0].t_world_camera"),
    (_empty_mask, "EMPTY_MASK", "views[1].mask"),
    (_mask_without_instance, "EMPTY_MASK", "views[0].mask"),
    (_float_mask, "BAD_DTYPE", "views[0].mask"),
    (_zero_depth_scale, "BAD_DEPTH", "views[0].depth_scale"),
    (_nan_float_depth, "NON_FINITE", "views[0].depth"),
    (_colour_depth, "BAD_SHAPE", "views[0].depth"),
    (_corrupt_png, "BAD_IMAGE", "views[0].depth"),
    (_no_intrinsics, "BAD_INTRINSICS", "views[0].intrinsics"),
    (_zero_focal, "BAD_INTRINSICS", "views[0].intrinsics"),
    (_no_species, "MISSING_SPECIES", "species"),
    (_zero_iterations, "BAD_PARAMETER", "parameters.max_iterations"),
    (_negative_weight, "BAD_PARAMETER", "parameters.depth_weight"),
    (_nan_weight, "BAD_PARAMETER", "parameters.mask_weight"),
    (_zero_hypotheses, "BAD_PARAMETER", "parameters.rotation_hypotheses"),
    (_tolerance_above_half, "BAD_PARAMETER", "parameters.relative_decrease_tolerance"),
    (_nothing_to_fit, "NOTHING_TO_FIT", "parameters"),
    (_too_many_views, "TOO_MANY_VIEWS", "views"),
    (_tiny_depth_scale, "BAD_DEPTH", "views[0].depth_scale"),
    (_far_points, "OUT_OF_RANGE", "points"),
    (_far_camera, "OUT_OF_RANGE", "views[1].t_world_camera"),
    (_huge_principal_point, "BAD_INTRINSICS", "views[0].intrinsics"),
    (_coverage_above_one, "BAD_PARAMETER", "parameters.restart_below_coverage"),
    (_negative_contradiction_bound, "BAD_PARAMETER", "parameters.max_contradicted_excess"),
    (_png_bomb_depth, "IMAGE_TOO_LARGE", "views[0].depth"),
    (_too_many_pixels_in_all, "IMAGE_TOO_LARGE", "views"),
    (_too_many_ray_samples, "BAD_PARAMETER", "parameters"),
    (_mesh_too_fine, "BAD_PARAMETER", "parameters.mesh_resolution_m"),
]


@pytest.mark.parametrize(
    ("corrupt", "reason", "field"),
    BAD_INPUTS,
    ids=[c.__name__.strip("_") for c, _, _ in BAD_INPUTS],
)
def test_bad_input_is_invalid_argument_with_reason(served, corrupt, reason, field):
    _, _, stub, _ = served
    request = _request()
    corrupt(request)
    with pytest.raises(grpc.RpcError) as caught:
        stub.Complete(request, timeout=10)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT, caught.value.details()
    info = error_info_from(caught.value)
    assert info is not None and info.reason == reason, caught.value.details()
    assert field in caught.value.details()
    _assert_serving(served)


def test_unknown_species_is_not_found(served):
    _, _, stub, _ = served
    request = _request()
    request.species = "banana"
    with pytest.raises(grpc.RpcError) as caught:
        stub.Complete(request, timeout=10)
    assert caught.value.code() == grpc.StatusCode.NOT_FOUND
    assert error_info_from(caught.value).reason == "UNKNOWN_SPECIES"
    assert "banana" in caught.value.details()
    _assert_serving(served)


# ---------------------------------------------------------------- happy path


def test_dense_raw_points_are_averaged_to_the_submap_density(served, prior):
    """200k raw points (e.g. back-projected depth) complete like a submap's few hundred: before
    the 3 mm voxel average, 100k such points took the clean-up 24 s and 5.4 GB."""
    from fruitmap.completer.pipeline import complete

    _, _, stub, _ = served
    dense = request_from_input(sphere_input(n_points=200_000), request_id="dense")
    assert len(dense.points.data) == 200_000 * 3 * 4
    remote = result_from_response(stub.Complete(dense, timeout=60))
    submap = complete(input_from_request(_request()), prior)
    # Over 4 training seeds of the tiny prior x 3 fit seeds the two centres were 0.3-6.2 mm
    # apart and the scales within 3.4 %: both fits stop after 5 iterations, far from converged.
    np.testing.assert_allclose(
        remote.T_world_object[:3, 3], submap.T_world_object[:3, 3], atol=0.012
    )
    assert remote.scale == pytest.approx(submap.scale, rel=0.1)
    _assert_serving(served)


def test_grpc_completion_equals_in_process(served, prior):
    from fruitmap.completer.pipeline import complete

    _, _, stub, _ = served
    request = _request()
    request.include_ply = True
    response = stub.Complete(request, timeout=60)
    assert response.request_id == "test"
    assert response.species == SPECIES
    remote = result_from_response(response)

    local = complete(input_from_request(request), prior)
    np.testing.assert_allclose(remote.T_world_object, local.T_world_object, atol=1e-5)
    np.testing.assert_allclose(remote.latent, local.latent, atol=1e-4)
    assert remote.scale == pytest.approx(local.scale, rel=1e-5)
    assert remote.iterations == local.iterations
    assert remote.status == local.status
    assert len(remote.vertices_world) == len(local.vertices_world) > 0
    np.testing.assert_allclose(remote.vertices_world, local.vertices_world, atol=1e-5)
    assert set(response.term_costs) == set(local.term_costs)
    assert response.timings.total_s > 0
    assert remote.observed_fraction == pytest.approx(local.observed_fraction, abs=1e-9)
    assert remote.contradicted_fraction == pytest.approx(local.contradicted_fraction, abs=1e-9)
    assert remote.points_contradicted_fraction == pytest.approx(
        local.points_contradicted_fraction, abs=1e-9
    )
    assert response.HasField("size")
    assert remote.size.height_m == pytest.approx(local.size.height_m, rel=1e-5)
    assert remote.size.equatorial_diameter_m == pytest.approx(
        local.size.equatorial_diameter_m, rel=1e-5
    )
    assert remote.size.volume_m3 == pytest.approx(local.size.volume_m3, rel=1e-5)
    assert remote.size.volume_watertight == local.size.volume_watertight
    assert (remote.size.mass_kg is None) == (local.size.mass_kg is None)

    import io

    import trimesh

    mesh = trimesh.load(io.BytesIO(response.mesh.ply), file_type="ply", process=False)
    assert len(mesh.vertices) == len(remote.vertices_world)
    assert len(mesh.faces) == len(remote.faces)
    _assert_serving(served)


def test_without_include_ply_no_ply_bytes(served):
    _, _, stub, _ = served
    response = stub.Complete(_request(), timeout=60)
    assert response.mesh.ply == b""
    assert len(response.mesh.vertices.data) > 0


def test_client_round_trip_and_info(served):
    server, _, _, _ = served
    with CompleterClient(f"127.0.0.1:{server.port}") as client:
        result = client.complete(sphere_input(), include_ply=False)
        assert result.species == SPECIES and len(result.faces) > 0
        assert [p.species for p in client.list_priors()] == [SPECIES]
        info = client.server_info()
        assert info.max_concurrent_requests == 1 and info.active_requests == 0


# ---------------------------------------------------------------- limits, deadline, cancel


def test_full_worker_is_resource_exhausted_with_retry_delay(served):
    _, servicer, stub, _ = served
    token = servicer._acquire_slot()  # a completion in flight holds the only slot
    try:
        with pytest.raises(grpc.RpcError) as caught:
            stub.Complete(_request(), timeout=10)
    finally:
        servicer._release_slot(token)
    assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert error_info_from(caught.value).reason == "WORKER_BUSY"
    assert retry_delay_s_from(caught.value) > 0
    stub.Complete(_request(), timeout=60)  # the slot is free again
    _assert_serving(served)


def test_client_retries_until_a_slot_frees(served):
    server, servicer, _, _ = served
    token = servicer._acquire_slot()
    threading.Timer(0.3, servicer._release_slot, args=(token,)).start()
    with CompleterClient(f"127.0.0.1:{server.port}", max_attempts=20) as client:
        assert len(client.complete(sphere_input()).faces) > 0


def test_client_gives_up_after_bounded_attempts(served):
    server, servicer, _, _ = served
    token = servicer._acquire_slot()
    try:
        client = CompleterClient(f"127.0.0.1:{server.port}", max_attempts=2)
        with client, pytest.raises(ResourceExhaustedError) as caught:
            client.complete(sphere_input())
    finally:
        servicer._release_slot(token)
    assert caught.value.reason == "WORKER_BUSY"
    assert caught.value.retry_after_s > 0


def test_deadline_stops_the_completion(served, slow_decoder):
    _, servicer, stub, _ = served
    slow_decoder.slow.set()
    try:
        with pytest.raises(grpc.RpcError) as caught:
            stub.Complete(_request(max_iterations=200), timeout=0.5)
        assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
        # The worker notices at its next iteration (each ~0.2 s here) and frees its slot.
        assert _wait_until(lambda: servicer.active_requests == 0)
    finally:
        slow_decoder.slow.clear()
    stub.Complete(_request(), timeout=60)
    _assert_serving(served)


def test_a_request_past_the_work_budget_ends_and_frees_its_slot(served, slow_decoder):
    """In-range parameters can ask for minutes of work; the operator's budget ends it."""
    _, servicer, stub, _ = served
    slow_decoder.slow.set()
    servicer.max_request_s = 0.5
    try:
        with pytest.raises(grpc.RpcError) as caught:
            stub.Complete(_request(max_iterations=200), timeout=60)
        assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        assert error_info_from(caught.value).reason == "WORK_BUDGET_EXCEEDED"
        assert retry_delay_s_from(caught.value) is None  # final: the same work would not fit
        assert servicer.active_requests == 0
    finally:
        servicer.max_request_s = None
        slow_decoder.slow.clear()
    stub.Complete(_request(), timeout=60)
    _assert_serving(served)


def test_cancellation_frees_the_worker(served, slow_decoder):
    _, servicer, stub, _ = served
    slow_decoder.slow.set()
    try:
        future = stub.Complete.future(_request(max_iterations=200), timeout=60)
        assert _wait_until(lambda: servicer.active_requests == 1)
        time.sleep(0.3)  # well inside the fit
        assert future.cancel()
        assert _wait_until(lambda: servicer.active_requests == 0)
    finally:
        slow_decoder.slow.clear()
    with pytest.raises(grpc.FutureCancelledError):
        future.result()
    stub.Complete(_request(), timeout=60)  # the next request is served
    _assert_serving(served)


def test_request_with_only_a_species_is_invalid(served):
    """A request with only a species (every other field unset) is rejected, not crashed on."""
    _, _, stub, _ = served
    with pytest.raises(grpc.RpcError) as caught:
        stub.Complete(completer_pb2.CompleteRequest(species=SPECIES), timeout=10)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert error_info_from(caught.value).reason == "TOO_FEW_POINTS"
    _assert_serving(served)


def test_unspecified_dtype_is_bad_dtype(served):
    _, _, stub, _ = served
    request = _request()
    request.points.CopyFrom(common_pb2.NDArray(shape=[100, 3], data=b"\0" * 1200))
    with pytest.raises(grpc.RpcError) as caught:
        stub.Complete(request, timeout=10)
    assert error_info_from(caught.value).reason == "BAD_DTYPE"
