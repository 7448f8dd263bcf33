"""CompleteRequest / CompleteResponse <-> completion domain types, with full validation.

The server decodes a client's request with `input_from_request` and encodes the result with
`response_from_result`; the client does the reverse (`request_from_input`, `result_from_response`).
Every rejection is an InvalidArgumentError whose `reason` says what kind of fault it is and
whose message names the field (`views[2].mask`), so a caller can fix its request:

    MISSING_SPECIES, TOO_FEW_POINTS, TOO_MANY_VIEWS, NON_FINITE, BAD_DTYPE, BAD_SHAPE,
    SIZE_MISMATCH, NOT_A_ROTATION, BAD_TRANSFORM, BAD_INTRINSICS, BAD_DEPTH, EMPTY_MASK,
    BAD_IMAGE, BAD_ENCODING, BAD_PARAMETER, NOTHING_TO_FIT, REQUEST_TOO_LARGE
    (request_memory.py), DEGENERATE_POINTS, POINTS_NOT_IN_VIEWS (point_geometry.py)
"""

from __future__ import annotations

import io
import math

import numpy as np

from fruitmap.completer import point_geometry, request_memory
from fruitmap.completer.parameters import CompletionParams, checked_params, parameter_type
from fruitmap.completer.types import (
    CompletionInput,
    CompletionResult,
    CompletionStatus,
    ViewObservation,
)
from fruitmap.errors import InvalidArgumentError
from fruitmap.rpc import arrays
from fruitmap.rpc.fruit_size_codec import size_from_proto, size_to_proto
from fruitmap.rpc.pose_spread_codec import pose_spread_from_proto, pose_spread_to_proto
from fruitmap.species import SPECIES
from fruitmap.v1 import completer_pb2

# Fewer points than this cannot constrain 7 pose + 32 shape unknowns robustly; a 3 mm fruit
# submap of even a small, mostly hidden strawberry holds several hundred.
MIN_POINTS = 50
# More views than this only cost time (the paper uses the frames of one pass, a handful).
MAX_VIEWS = 32
# Pixels of all depth and mask images of a request together (32 views of 1024 x 1024 crops;
# five 640 x 480 frames are 3 M). Checked from the image headers before anything is decoded:
# decoded and converted, each pixel costs a completion about 25 bytes.
MAX_REQUEST_PIXELS = 64 * 1024 * 1024
# Ray samples per LM iteration at most: views x (G_f + G_b) x (N + 1). The paper's sampling on
# five views is 93k; 760k samples took one pepper 3.2 s and 100 MB more on a 2-core CPU.
MAX_RAY_SAMPLES = 1_000_000
# Depth PNGs carry millimetres: the sequence folder's and RealSense's convention.
DEPTH_SCALE_MM = 1000.0
# Accepted depth_scale of uint16 depth (units per metre): 1 (metres) to 1e6 (micrometres). A
# scale that float32 cannot hold would turn every depth into 0 or Inf.
DEPTH_SCALE_RANGE = (1.0, 1e6)
# World coordinates (points, camera positions) within +-100 km: a greenhouse's local frame. Larger
# values (e.g. UTM coordinates) leave float32 points centimetre steps and overflow the fit.
MAX_COORDINATE_M = 1e5

_STATUS_TO_PROTO = {
    CompletionStatus.CONVERGED: completer_pb2.COMPLETION_STATUS_CONVERGED,
    CompletionStatus.MAX_ITERATIONS: completer_pb2.COMPLETION_STATUS_MAX_ITERATIONS,
    CompletionStatus.IMPLAUSIBLE: completer_pb2.COMPLETION_STATUS_IMPLAUSIBLE,
}
_STATUS_FROM_PROTO = {code: status for status, code in _STATUS_TO_PROTO.items()}

# The parameters a request carries: the CompletionParams fields that CompletionParameters has.
WIRE_PARAMETERS: tuple[str, ...] = tuple(
    name
    for name in CompletionParams.model_fields
    if name in completer_pb2.CompletionParameters.DESCRIPTOR.fields_by_name
)
# Every parameter a request may override, with its type (the CLI's `--param NAME=VALUE`).
OVERRIDABLE_PARAMETERS: dict[str, type] = {name: parameter_type(name) for name in WIRE_PARAMETERS}


def _invalid(message: str, reason: str, field: str) -> InvalidArgumentError:
    return InvalidArgumentError(message, reason=reason, metadata={"field": field})


# ---------------------------------------------------------------- request: proto -> domain


def points_from_proto(message, field: str = "points") -> np.ndarray:
    """(N, 3) float64 world points; rejects wrong dtype/shape, too few and non-finite points."""
    points = arrays.ndarray_from_proto(
        message, field, dtypes=("float32", "float64"), ndim=2, last_dim=3
    )
    if len(points) < MIN_POINTS:
        raise _invalid(
            f"{field}: {len(points)} points given, at least {MIN_POINTS} are needed",
            "TOO_FEW_POINTS",
            field,
        )
    if not np.all(np.isfinite(points)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(points), axis=1)))
        raise _invalid(f"{field}: {bad} points contain NaN or Inf", "NON_FINITE", field)
    far = np.abs(points).max(axis=1) > MAX_COORDINATE_M
    if far.any():
        raise _invalid(
            f"{field}: {int(far.sum())} points lie beyond +-{MAX_COORDINATE_M:g} m; send them "
            "in a local world frame",
            "OUT_OF_RANGE",
            field,
        )
    return points.astype(np.float64)


def _single_channel(image_message, field: str) -> np.ndarray:
    image = arrays.image_from_proto(image_message, field)
    if image.ndim != 2:
        raise _invalid(
            f"{field}: must be single channel, got shape {image.shape}", "BAD_SHAPE", field
        )
    return image


def _depth_from_proto(view, field: str) -> np.ndarray:
    depth = _single_channel(view.depth, f"{field}.depth")
    if depth.dtype == np.uint16:
        scale = view.depth_scale
        low, high = DEPTH_SCALE_RANGE
        if not (math.isfinite(scale) and low <= scale <= high):
            raise _invalid(
                f"{field}.depth_scale: must be in [{low:g}, {high:g}] units per metre for uint16 "
                f"depth (1000 = mm), got {scale}",
                "BAD_DEPTH",
                f"{field}.depth_scale",
            )
        return (depth.astype(np.float32) / np.float32(scale)).astype(np.float32)
    if depth.dtype == np.float32:
        # Float depth is metres already; depth_scale is ignored.
        if not np.all(np.isfinite(depth)):
            raise _invalid(
                f"{field}.depth: float depth contains NaN or Inf (use 0 for no measurement)",
                "NON_FINITE",
                f"{field}.depth",
            )
        if np.any(depth < 0):
            raise _invalid(f"{field}.depth: negative depth values", "BAD_DEPTH", f"{field}.depth")
        return depth
    raise _invalid(
        f"{field}.depth: dtype {depth.dtype} not accepted (uint16 x depth_scale, or float32 m)",
        "BAD_DTYPE",
        f"{field}.depth",
    )


def _mask_from_proto(view, field: str) -> np.ndarray:
    mask = _single_channel(view.mask, f"{field}.mask")
    if mask.dtype not in (np.uint8, np.uint16):
        raise _invalid(
            f"{field}.mask: dtype {mask.dtype} not accepted (uint8 or uint16)",
            "BAD_DTYPE",
            f"{field}.mask",
        )
    return mask != view.instance_id if view.instance_id == 0 else mask == view.instance_id


def view_from_proto(view, field: str) -> ViewObservation:
    """One validated view: rigid pose, valid intrinsics matching the images, a non-empty mask."""
    if not view.HasField("intrinsics"):
        raise _invalid(f"{field}.intrinsics: missing", "BAD_INTRINSICS", f"{field}.intrinsics")
    K = arrays.intrinsics_from_proto(view.intrinsics, f"{field}.intrinsics")
    T_world_camera = arrays.se3_from_proto(view.t_world_camera, f"{field}.t_world_camera")
    if np.abs(T_world_camera[:3, 3]).max() > MAX_COORDINATE_M:
        raise _invalid(
            f"{field}.t_world_camera: the camera lies beyond +-{MAX_COORDINATE_M:g} m; send poses "
            "in a local world frame",
            "OUT_OF_RANGE",
            f"{field}.t_world_camera",
        )
    depth_m = _depth_from_proto(view, field)
    mask = _mask_from_proto(view, field)
    if mask.shape != depth_m.shape:
        raise _invalid(
            f"{field}: mask is {mask.shape[1]}x{mask.shape[0]} but depth is "
            f"{depth_m.shape[1]}x{depth_m.shape[0]} (W x H); they must be the same crop",
            "SIZE_MISMATCH",
            f"{field}.mask",
        )
    height, width = depth_m.shape
    if (view.intrinsics.width, view.intrinsics.height) != (width, height):
        raise _invalid(
            f"{field}.intrinsics: says {view.intrinsics.width}x{view.intrinsics.height} but the "
            f"images are {width}x{height}",
            "SIZE_MISMATCH",
            f"{field}.intrinsics",
        )
    if not mask.any():
        raise _invalid(
            f"{field}.mask: no pixel belongs to the fruit"
            + (f" (instance_id {view.instance_id})" if view.instance_id else ""),
            "EMPTY_MASK",
            f"{field}.mask",
        )
    return ViewObservation(K=K, T_world_camera=T_world_camera, depth_m=depth_m, mask=mask)


def params_from_proto(message) -> CompletionParams:
    """The request's overrides (the fields it sets), each range-checked."""
    return checked_params(
        {name: getattr(message, name) for name in WIRE_PARAMETERS if message.HasField(name)}
    )


def input_from_request(request) -> CompletionInput:
    """Validates a CompleteRequest and returns the CompletionInput it describes."""
    species = request.species.strip()
    if not species:
        raise _invalid(
            "species: must name a species (e.g. sweet_pepper)", "MISSING_SPECIES", "species"
        )
    if not request.HasField("points"):
        raise _invalid(f"points: missing (N x 3, N >= {MIN_POINTS})", "TOO_FEW_POINTS", "points")
    points = points_from_proto(request.points)
    if len(request.views) > MAX_VIEWS:
        raise _invalid(
            f"views: {len(request.views)} given, at most {MAX_VIEWS} accepted",
            "TOO_MANY_VIEWS",
            "views",
        )
    params = params_from_proto(request.parameters)
    views_used = bool(request.views) and (params.use_depth_term or params.use_mask_term)
    samples = (
        len(request.views)
        * (params.foreground_pixels + params.background_pixels)
        * (params.ray_samples + 1)
    )
    if views_used and samples > MAX_RAY_SAMPLES:
        raise _invalid(
            f"parameters: {len(request.views)} views x ({params.foreground_pixels} + "
            f"{params.background_pixels} pixels) x ({params.ray_samples} + 1) samples per ray "
            f"= {samples} ray samples per iteration, more than {MAX_RAY_SAMPLES}; use fewer "
            "pixels, samples or views",
            "BAD_PARAMETER",
            "parameters",
        )
    # Sizes from the image headers first: nothing is decoded for a request that is too large.
    memory = request_memory.estimate_from_request(request, points=len(points))
    pixels = memory.pixels
    if pixels > MAX_REQUEST_PIXELS:
        raise _invalid(
            f"views: the depth and mask images hold {pixels} pixels in total, at most "
            f"{MAX_REQUEST_PIXELS} are accepted; crop the views to the fruit's padded box",
            "IMAGE_TOO_LARGE",
            "views",
        )
    request_memory.check(memory)
    views = [view_from_proto(view, f"views[{i}]") for i, view in enumerate(request.views)]
    if not params.use_surface_term and not views_used:
        raise _invalid(
            "parameters: the surface term is off and no view feeds a rendering term, "
            "so nothing constrains the fit",
            "NOTHING_TO_FIT",
            "parameters",
        )
    point_geometry.check_not_a_line(points)
    if species in SPECIES:  # an unknown one is NOT_FOUND once the prior is looked up
        point_geometry.check_views_see_points(points, views, SPECIES[species].radius_bound_m)
    return CompletionInput(species=species, points_world=points, views=views, params=params)


# ---------------------------------------------------------------- request: domain -> proto


def view_to_proto(view: ViewObservation, encoding: str = "png") -> completer_pb2.View:
    """A View message: depth as uint16 millimetres and the mask as 8-bit 0/255, PNG by default."""
    depth_m = np.nan_to_num(np.asarray(view.depth_m, dtype=np.float64), nan=0.0, posinf=0.0)
    depth_mm = np.clip(np.round(depth_m * DEPTH_SCALE_MM), 0, np.iinfo(np.uint16).max)
    mask = np.asarray(view.mask, dtype=bool).astype(np.uint8) * np.uint8(255)
    height, width = depth_mm.shape
    return completer_pb2.View(
        intrinsics=arrays.intrinsics_to_proto(view.K, width, height),
        t_world_camera=arrays.se3_to_proto(view.T_world_camera),
        depth=arrays.image_to_proto(depth_mm.astype(np.uint16), encoding),
        depth_scale=DEPTH_SCALE_MM,
        mask=arrays.image_to_proto(mask, encoding),
        instance_id=0,
    )


def params_to_proto(params: CompletionParams) -> completer_pb2.CompletionParameters:
    """The fields `params` sets, so that the server's (and the species') defaults keep applying
    to the rest. A set field the API has no field for is BAD_PARAMETER: it would be lost."""
    message = completer_pb2.CompletionParameters()
    for name, value in params.overrides().items():
        if name not in OVERRIDABLE_PARAMETERS:
            raise _invalid(
                f"parameters.{name}: not part of the API's CompletionParameters; it can only be "
                "set for an in-process completion",
                "BAD_PARAMETER",
                f"parameters.{name}",
            )
        try:
            setattr(message, name, value)
        except (ValueError, TypeError):  # an unvalidated copy, e.g. a negative uint32
            field = f"parameters.{name}"
            raise _invalid(f"{field}: {value!r} cannot be sent", "BAD_PARAMETER", field) from None
    return message


def request_from_input(
    inp: CompletionInput, *, include_ply: bool = False, request_id: str = ""
) -> completer_pb2.CompleteRequest:
    return completer_pb2.CompleteRequest(
        species=inp.species,
        points=arrays.ndarray_to_proto(np.asarray(inp.points_world, dtype=np.float32)),
        views=[view_to_proto(view) for view in inp.views],
        parameters=params_to_proto(inp.params),
        include_ply=include_ply,
        request_id=request_id,
    )


# ---------------------------------------------------------------- response


def mesh_ply_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary little-endian PLY of a triangle mesh."""
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices), np.asarray(faces), process=False)
    buffer = io.BytesIO()
    buffer.write(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    return buffer.getvalue()


def response_from_result(
    result: CompletionResult, *, request_id: str = "", include_ply: bool = False
) -> completer_pb2.CompleteResponse:
    ply = mesh_ply_bytes(result.vertices_world, result.faces) if include_ply else b""
    timings = result.timings
    response = completer_pb2.CompleteResponse(
        request_id=request_id,
        species=result.species,
        t_world_object=arrays.sim3_to_proto(result.T_world_object),
        scale=float(result.scale),
        latent=np.asarray(result.latent, dtype=np.float32).tolist(),
        mesh=arrays.mesh_to_proto(result.vertices_world, result.faces, ply),
        status=_STATUS_TO_PROTO[result.status],
        status_message=result.status_message,
        iterations=int(result.iterations),
        converged=bool(result.converged),
        term_costs={name: float(cost) for name, cost in result.term_costs.items()},
        cost_history=[float(cost) for cost in result.cost_history],
        timings=completer_pb2.Timings(
            total_s=timings.get("total_s", 0.0),
            initialise_s=timings.get("initialise_s", 0.0),
            optimise_s=timings.get("optimise_s", 0.0),
            mesh_s=timings.get("mesh_s", 0.0),
        ),
        observed_fraction=float(result.observed_fraction),
        contradicted_fraction=float(result.contradicted_fraction),
        points_contradicted_fraction=float(result.points_contradicted_fraction),
    )
    if result.size is not None:
        response.size.CopyFrom(size_to_proto(result.size))
    if result.pose_spread is not None:
        response.pose_spread.CopyFrom(pose_spread_to_proto(result.pose_spread))
    return response


def result_from_response(response: completer_pb2.CompleteResponse) -> CompletionResult:
    vertices, faces = arrays.mesh_from_proto(response.mesh, "mesh")
    timings = response.timings
    return CompletionResult(
        species=response.species,
        T_world_object=arrays.sim3_from_proto(response.t_world_object, "t_world_object"),
        scale=response.scale,
        latent=np.asarray(response.latent, dtype=np.float32),
        vertices_world=vertices.astype(np.float32),
        faces=faces.astype(np.int32),
        status=_STATUS_FROM_PROTO.get(response.status, CompletionStatus.MAX_ITERATIONS),
        status_message=response.status_message,
        iterations=response.iterations,
        converged=response.converged,
        term_costs=dict(response.term_costs),
        cost_history=list(response.cost_history),
        timings={
            "total_s": timings.total_s,
            "initialise_s": timings.initialise_s,
            "optimise_s": timings.optimise_s,
            "mesh_s": timings.mesh_s,
        },
        observed_fraction=response.observed_fraction,
        contradicted_fraction=response.contradicted_fraction,
        points_contradicted_fraction=response.points_contradicted_fraction,
        size=size_from_proto(response.size) if response.HasField("size") else None,
        pose_spread=pose_spread_from_proto(response.pose_spread)
        if response.HasField("pose_spread")
        else None,
    )
