"""MapperService: translates fruitmap.v1 messages to sessions and fruits and back.

No mapping here: sessions and their Mappers live in session.py, errors become statuses in one
place (fruitmap.rpc.status). StreamFrames reads one frame, integrates it and acknowledges it
before it reads the next, so a robot that sends faster than the mapper integrates is held back
by gRPC's flow control instead of filling memory (docs/api.md, "MapperService for clients",
flow control).
"""

from __future__ import annotations

import csv
import io
import tempfile
import threading
import time
import zipfile
from pathlib import Path

import numpy as np

from fruitmap.errors import (
    FailedPreconditionError,
    InvalidArgumentError,
    NotFoundError,
    UnavailableError,
)
from fruitmap.mapper.map.fruit_submap import FruitStatus, FruitSubmap
from fruitmap.mapper.metrics import MapperMetrics
from fruitmap.mapper.session import SessionInfo, SessionRegistry, SessionState
from fruitmap.rpc.arrays import intrinsics_from_proto, mesh_to_proto, sim3_to_proto
from fruitmap.rpc.fruit_size_codec import size_to_proto
from fruitmap.rpc.pose_spread_codec import pose_spread_to_proto
from fruitmap.rpc.status import translate_errors
from fruitmap.v1 import common_pb2, mapper_pb2, mapper_pb2_grpc

MAX_PAGE_SIZE = 1000
DEFAULT_PAGE_SIZE = 100
EXPORT_CHUNK_BYTES = 1 << 20
WATCH_POLL_S = 0.5

_STATUS_TO_PROTO = {
    FruitStatus.TRACKING: mapper_pb2.FRUIT_STATUS_TRACKING,
    FruitStatus.FROZEN: mapper_pb2.FRUIT_STATUS_FROZEN,
    FruitStatus.COMPLETING: mapper_pb2.FRUIT_STATUS_COMPLETING,
    FruitStatus.COMPLETED: mapper_pb2.FRUIT_STATUS_COMPLETED,
    FruitStatus.IMPLAUSIBLE: mapper_pb2.FRUIT_STATUS_IMPLAUSIBLE,
    FruitStatus.FAILED: mapper_pb2.FRUIT_STATUS_FAILED,
}
_SESSION_STATE = {
    SessionState.OPEN: mapper_pb2.SESSION_STATE_OPEN,
    SessionState.CLOSING: mapper_pb2.SESSION_STATE_CLOSING,
    SessionState.CLOSED: mapper_pb2.SESSION_STATE_CLOSED,
}
_FRAME_STATUS = {
    "integrated": mapper_pb2.FRAME_STATUS_INTEGRATED,
    "rejected": mapper_pb2.FRAME_STATUS_REJECTED,
    "duplicate": mapper_pb2.FRAME_STATUS_DUPLICATE,
}


def session_to_proto(session) -> mapper_pb2.Session:
    counts = session.counts()
    message = mapper_pb2.Session(
        session_id=session.session_id,
        robot_id=session.info.robot_id,
        state=_SESSION_STATE[session.state],
        frames_integrated=session.mapper.frames_integrated,
        fruits_total=counts["total"],
        fruits_completed=counts["completed"],
        fruits_pending=counts["pending"],
        fruits_failed=counts["failed"],
        fruits_tracking=counts["tracking"],
        frames_rejected=session.frames_rejected,
        created_unix_s=session.info.created_unix_s,
        checkpoint_unix_s=session.checkpoint_unix_s,
    )
    if session.mapper.last_frame_index is not None:
        message.last_frame_index = session.mapper.last_frame_index
    for name, value in session.mapper.settings.model_dump().items():
        message.map_settings[name] = str(value)
    return message


def fruit_to_proto(session_id: str, submap: FruitSubmap, include_mesh: bool) -> mapper_pb2.Fruit:
    message = mapper_pb2.Fruit(
        session_id=session_id,
        fruit_id=submap.fruit_id,
        species=submap.species,
        status=_STATUS_TO_PROTO[submap.status],
        status_message=submap.status_message[:1000],
        observations=submap.sightings,
    )
    result = submap.result
    if result is not None:
        message.t_world_object.CopyFrom(sim3_to_proto(result.T_world_object))
        message.scale = result.scale
        message.latent.extend(float(x) for x in result.latent)
        message.observed_fraction = result.observed_fraction
        message.contradicted_fraction = result.contradicted_fraction
        message.points_contradicted_fraction = result.points_contradicted_fraction
        message.iterations = result.iterations
        message.completion_s = float(result.timings.get("total_s", 0.0))
        if result.size is not None:
            message.size.CopyFrom(size_to_proto(result.size))
        if result.pose_spread is not None:
            message.pose_spread.CopyFrom(pose_spread_to_proto(result.pose_spread))
        centre = result.T_world_object[:3, 3]
    else:
        centre = submap.centre()
    if centre is not None:
        message.centre.CopyFrom(common_pb2.Vector3(x=centre[0], y=centre[1], z=centre[2]))
    if include_mesh and result is not None:
        import trimesh

        mesh = trimesh.Trimesh(result.vertices_world, result.faces, process=False)
        ply = mesh.export(file_type="ply")
        message.mesh.CopyFrom(mesh_to_proto(result.vertices_world, result.faces, ply=ply))
    return message


def _page(request_token: str) -> int:
    """The fruit id (or session index) a page starts after."""
    if not request_token:
        return 0
    try:
        return int(request_token)
    except ValueError:
        raise InvalidArgumentError(
            f"page_token {request_token[:40]!r} is not one this server gave",
            reason="BAD_PAGE_TOKEN",
        ) from None


def _page_size(size: int) -> int:
    return DEFAULT_PAGE_SIZE if size == 0 else min(int(size), MAX_PAGE_SIZE)


class MapperServicer(mapper_pb2_grpc.MapperServiceServicer):
    def __init__(self, registry: SessionRegistry, metrics: MapperMetrics | None = None):
        self.registry = registry
        self.metrics = metrics or MapperMetrics()
        # Set once the checkpointed sessions are restored: before, a robot asking for its
        # session would be told it does not exist.
        self.ready = threading.Event()

    def _check_ready(self) -> None:
        if not self.ready.is_set():
            raise UnavailableError(
                "the mapper is restoring its sessions; retry in a moment", reason="RESTORING"
            )

    # -- sessions -----------------------------------------------------------------------------

    @translate_errors
    def CreateSession(self, request, context):
        self._check_ready()
        K = size = None
        if request.HasField("intrinsics"):
            K = intrinsics_from_proto(request.intrinsics, "intrinsics")
            size = (int(request.intrinsics.height), int(request.intrinsics.width))
            if min(size) <= 0:
                raise InvalidArgumentError(
                    "intrinsics: width and height must be positive", reason="BAD_INTRINSICS"
                )
        info = SessionInfo(
            session_id=request.session_id,
            robot_id=request.robot_id[:200],
            K=K,
            size=size,
            depth_scale=request.depth_scale or 1000.0,
        )
        session = self.registry.create(info, dict(request.map_settings))
        return mapper_pb2.CreateSessionResponse(session=session_to_proto(session))

    @translate_errors
    def GetSession(self, request, context):
        self._check_ready()
        session = self.registry.get(request.session_id)
        return mapper_pb2.GetSessionResponse(session=session_to_proto(session))

    @translate_errors
    def ListSessions(self, request, context):
        self._check_ready()
        sessions = self.registry.list()
        start = _page(request.page_token)
        size = _page_size(request.page_size)
        page = sessions[start : start + size]
        next_token = str(start + size) if start + size < len(sessions) else ""
        return mapper_pb2.ListSessionsResponse(
            sessions=[session_to_proto(s) for s in page], next_page_token=next_token
        )

    @translate_errors
    def CloseSession(self, request, context):
        self._check_ready()
        session = self.registry.get(request.session_id)
        if session.state is SessionState.CLOSED:
            raise FailedPreconditionError(
                f"session {session.session_id} is closed already", reason="SESSION_CLOSED"
            )
        remaining = context.time_remaining()
        # Leave a moment of the deadline to answer in.
        timeout = None if remaining is None else max(0.0, remaining - 0.5)
        session.close(wait=request.wait_for_completion, timeout_s=timeout)
        return mapper_pb2.CloseSessionResponse(session=session_to_proto(session))

    # -- frames -------------------------------------------------------------------------------

    @translate_errors
    def StreamFrames(self, request_iterator, context):
        self._check_ready()
        for session, decoded, start in _decoded_ahead(self.registry, request_iterator):
            if decoded is None:
                self.metrics.observe_frame("rejected")
                yield mapper_pb2.StreamFramesResponse(
                    status=mapper_pb2.FRAME_STATUS_REJECTED,
                    message="the request holds no frame",
                    reason="MISSING_FRAME",
                )
                continue
            ack = session.integrate(decoded)
            response = mapper_pb2.StreamFramesResponse(
                frame_index=ack.index,
                status=_FRAME_STATUS[ack.status],
                message=ack.message[:1000],
                reason=ack.reason,
                integrate_s=time.perf_counter() - start,
            )
            if ack.report is not None:
                response.fruits_tracked = ack.report.fruits_tracked
                response.new_fruit_ids.extend(ack.report.new_fruit_ids)
                response.frozen_fruit_ids.extend(ack.report.frozen_fruit_ids)
                for label, fruit_id in sorted(ack.report.fruit_of_label.items()):
                    response.label_fruits.add(label=label, fruit_id=fruit_id)
            self.metrics.observe_frame(ack.status, response.integrate_s)
            yield response

    # -- fruits -------------------------------------------------------------------------------

    @translate_errors
    def ListFruits(self, request, context):
        self._check_ready()
        session = self.registry.get(request.session_id)
        wanted = {s for s, p in _STATUS_TO_PROTO.items() if p in set(request.statuses)}
        with session.mapper.locked():
            fruits = [
                s
                for s in session.mapper.fruits()
                if (not request.species or s.species == request.species)
                and (not wanted or s.status in wanted)
            ]
            after = _page(request.page_token)
            size = _page_size(request.page_size)
            page = [s for s in fruits if s.fruit_id > after][:size]
            more = bool(page) and page[-1].fruit_id < fruits[-1].fruit_id
            messages = [fruit_to_proto(session.session_id, s, False) for s in page]
        return mapper_pb2.ListFruitsResponse(
            fruits=messages,
            next_page_token=str(page[-1].fruit_id) if more else "",
            total_size=len(fruits),
        )

    @translate_errors
    def GetFruit(self, request, context):
        self._check_ready()
        session = self.registry.get(request.session_id)
        with session.mapper.locked():
            submap = session.mapper.map.fruit(request.fruit_id)
            if submap is None:
                raise NotFoundError(
                    f"session {session.session_id} has no fruit {request.fruit_id}",
                    reason="UNKNOWN_FRUIT",
                )
            message = fruit_to_proto(session.session_id, submap, request.include_mesh)
        return mapper_pb2.GetFruitResponse(fruit=message)

    @translate_errors
    def ExportMap(self, request, context):
        self._check_ready()
        session = self.registry.get(request.session_id)
        data, filename = _export(session, request.format)
        for start in range(0, max(len(data), 1), EXPORT_CHUNK_BYTES):
            response = mapper_pb2.ExportMapResponse(chunk=data[start : start + EXPORT_CHUNK_BYTES])
            if start == 0:
                response.filename = filename
                response.total_bytes = len(data)
            yield response

    @translate_errors
    def WatchFruits(self, request, context):
        self._check_ready()
        session = self.registry.get(request.session_id)
        existing = []
        if request.include_existing:
            existing = [s.fruit_id for s in session.mapper.fruits() if s.status.is_done]
        watcher = session.watchers.subscribe(existing)
        try:
            while context.is_active():
                ids, ended = watcher.next_ids(WATCH_POLL_S)
                for fruit_id in ids:
                    with session.mapper.locked():
                        submap = session.mapper.map.fruit(fruit_id)
                        message = fruit_to_proto(session.session_id, submap, False)
                    yield mapper_pb2.WatchFruitsResponse(fruit=message)
                if ended:
                    return
        finally:
            watcher.close()


def _decoded_ahead(registry, request_iterator):
    """(session, decoded frame or None, decode start time) per request, in order; requests
    are decoded ahead on threads while the caller integrates (fruitmap.mapper.decode_ahead).
    At most LOOKAHEAD frames wait decoded: the stream's memory stays bounded and a slow
    mapper slows the robot through gRPC's flow control."""
    from fruitmap.mapper.decode_ahead import decoded_in_order

    def decode(request):
        start = time.perf_counter()
        session = registry.get(request.session_id)  # an unknown session ends the stream
        if not request.HasField("frame"):
            return session, None, start
        return session, session.decode(request.frame), start

    yield from decoded_in_order(request_iterator, decode)


# The CSV export's size columns (docs/completer.md, "Fruit size"); empty where unknown.
SIZE_COLUMNS = [
    "height_m",
    "equatorial_diameter_m",
    "volume_m3",
    "mass_kg",
    "diameter_min_m",
    "diameter_max_m",
]


def _size_cells(size: dict | None) -> list[str]:
    """The SIZE_COLUMNS cells of a fruits.json `size` object (None: all empty)."""
    size = size or {}
    spread = size.get("diameter_range_m") or {}
    values = [
        size.get("height_m"),
        size.get("equatorial_diameter_m"),
        size.get("volume_m3"),
        size.get("mass_kg"),
        spread.get("min"),
        spread.get("max"),
    ]
    return ["" if value is None else f"{value:.9g}" for value in values]


# The CSV export's pose spread columns (docs/completer.md, "Pose spread"); empty with one fit.
POSE_SPREAD_COLUMNS = ["axis_spread_deg", "axis_determined"]


def _pose_spread_cells(spread: dict | None) -> list[str]:
    """The POSE_SPREAD_COLUMNS cells of a fruits.json `pose_spread` object (None: empty)."""
    if spread is None:
        return ["", ""]
    return [f"{spread['axis_spread_deg']:.9g}", "true" if spread["axis_determined"] else "false"]


def _export(session, export_format) -> tuple[bytes, str]:
    from fruitmap.mapper.pipeline import fruit_record, write_map

    name = session.session_id
    if export_format in (mapper_pb2.EXPORT_FORMAT_UNSPECIFIED, mapper_pb2.EXPORT_FORMAT_JSON):
        with tempfile.TemporaryDirectory() as folder:
            with session.mapper.locked():
                write_map(session.mapper, folder)
            return (Path(folder) / "fruits.json").read_bytes(), f"{name}-fruits.json"
    if export_format == mapper_pb2.EXPORT_FORMAT_CSV:
        text = io.StringIO()
        writer = csv.writer(text)
        columns = ["id", "species", "status", "observations", "x", "y", "z", "scale"]
        writer.writerow(columns + SIZE_COLUMNS + POSE_SPREAD_COLUMNS)
        with session.mapper.locked():
            for submap in session.mapper.fruits():
                record = fruit_record(submap)
                centre = (
                    np.asarray(record.T_world_object)[:3, 3]
                    if record.T_world_object is not None
                    else np.asarray(record.extra.get("centre_observed") or [np.nan] * 3)
                )
                writer.writerow(
                    [record.id, record.species, record.status, record.observations]
                    + [f"{c:.6f}" for c in centre]
                    + ["" if record.scale is None else f"{record.scale:.6f}"]
                    + _size_cells(record.extra.get("size"))
                    + _pose_spread_cells(record.extra.get("pose_spread"))
                )
        return text.getvalue().encode(), f"{name}-fruits.csv"
    if export_format == mapper_pb2.EXPORT_FORMAT_ZIP:
        with tempfile.TemporaryDirectory() as folder:
            with session.mapper.locked():
                write_map(session.mapper, folder, {"session": session.session_id})
            buffer = io.BytesIO()
            with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
                for path in sorted(Path(folder).rglob("*")):
                    if path.is_file():
                        archive.write(path, path.relative_to(folder).as_posix())
            return buffer.getvalue(), f"{name}.zip"
    raise InvalidArgumentError(f"unknown export format {export_format}", reason="BAD_FORMAT")
