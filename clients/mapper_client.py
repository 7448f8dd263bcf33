"""A client of MapperService for robots (sessions, frame streaming that resumes after a
reconnect) and farm-management backends (fruit queries, export, watch).

The streamer sends frames from an iterator and reads one acknowledgement per frame. When the
connection breaks (the mapper restarted, the network dropped), it asks GetSession for the last
frame the mapper integrated and resumes with the frames after it, so no frame is lost or
integrated twice; frames the mapper lost in a restart (after its last checkpoint) are sent
again, which is why a robot must keep its recent frames until they are checkpointed.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import grpc

from fruitmap import errors
from fruitmap.clients.completer_client import channel_target, domain_error
from fruitmap.rpc import request_id
from fruitmap.rpc.channel_client import ChannelClient
from fruitmap.rpc.client_security import ClientSecurity
from fruitmap.v1 import mapper_pb2, mapper_pb2_grpc

RECONNECT_CODES = (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED)


@dataclass
class StreamSummary:
    integrated: int = 0
    rejected: int = 0
    duplicates: int = 0
    reconnects: int = 0
    # Per rejected frame: (sequence number, reason, message).
    rejections: list[tuple[int, str, str]] = field(default_factory=list)


class MapperClient(ChannelClient):
    """Talks to one mapper server (`HOST:PORT`), with the TLS and token of `security`."""

    def __init__(
        self,
        target: str,
        *,
        timeout_s: float = 30.0,
        max_message_mib: float = 64.0,
        security: ClientSecurity | None = None,
    ):
        super().__init__(channel_target(target), max_message_mib=max_message_mib, security=security)
        self.timeout_s = timeout_s
        self._stub = mapper_pb2_grpc.MapperServiceStub(self._channel)

    def _call(self, method, request, timeout_s: float | None = None, wait_for_ready=False):
        try:
            return method(
                request,
                timeout=timeout_s or self.timeout_s,
                wait_for_ready=wait_for_ready,
                metadata=_new_request_id(),
            )
        except grpc.RpcError as rpc_error:
            raise domain_error(rpc_error, "mapper") from None

    # -- sessions -----------------------------------------------------------------------------

    def create_session(
        self,
        *,
        session_id: str = "",
        robot_id: str = "",
        intrinsics=None,
        depth_scale: float = 1000.0,
        map_settings: dict[str, object] | None = None,
    ) -> mapper_pb2.Session:
        request = mapper_pb2.CreateSessionRequest(
            session_id=session_id, robot_id=robot_id, depth_scale=depth_scale
        )
        if intrinsics is not None:
            request.intrinsics.CopyFrom(intrinsics)
        for name, value in (map_settings or {}).items():
            request.map_settings[name] = str(value)
        return self._call(self._stub.CreateSession, request).session

    def get_session(self, session_id: str, *, wait_for_ready: bool = False) -> mapper_pb2.Session:
        request = mapper_pb2.GetSessionRequest(session_id=session_id)
        return self._call(self._stub.GetSession, request, wait_for_ready=wait_for_ready).session

    def list_sessions(self) -> list[mapper_pb2.Session]:
        sessions, token = [], ""
        while True:
            page = self._call(
                self._stub.ListSessions, mapper_pb2.ListSessionsRequest(page_token=token)
            )
            sessions += list(page.sessions)
            token = page.next_page_token
            if not token:
                return sessions

    def close_session(
        self, session_id: str, *, wait_for_completion: bool = True, timeout_s: float = 600.0
    ) -> mapper_pb2.Session:
        request = mapper_pb2.CloseSessionRequest(
            session_id=session_id, wait_for_completion=wait_for_completion
        )
        return self._call(self._stub.CloseSession, request, timeout_s=timeout_s).session

    # -- frames -------------------------------------------------------------------------------

    def stream_frames(
        self,
        session_id: str,
        frames: Callable[[int | None], Iterable],
        *,
        on_ack: Callable[[mapper_pb2.StreamFramesResponse], None] | None = None,
        max_reconnects: int = 20,
        reconnect_window_s: float = 120.0,
    ) -> StreamSummary:
        """Streams Frame messages and reads their acknowledgements, resuming after a broken
        connection. `frames(after)` yields the frames whose sequence number is above `after`
        (None: all of them), in order; it is called again, with the last number the mapper
        reports as integrated, after each reconnect. A yielded StreamFramesRequest (such as
        `sequence_frames(..., requests=True)` makes) is sent as it is, which spares a copy of
        its images; a Frame is wrapped in one."""
        summary = StreamSummary()
        after: int | None = None
        metadata = _new_request_id()  # one id for the stream, its reconnects included
        while True:
            try:
                for response in self._stub.StreamFrames(
                    (_request(session_id, frame) for frame in frames(after)),
                    wait_for_ready=summary.reconnects > 0,
                    metadata=metadata,
                ):
                    _count(summary, response)
                    if on_ack is not None:
                        on_ack(response)
                return summary
            except grpc.RpcError as rpc_error:
                if rpc_error.code() not in RECONNECT_CODES or summary.reconnects >= max_reconnects:
                    raise domain_error(rpc_error, "mapper") from None
            summary.reconnects += 1
            after = self._resume_point(session_id, reconnect_window_s)

    def _resume_point(self, session_id: str, window_s: float) -> int | None:
        """The last frame the (maybe restarted) mapper integrated, waiting for it to be back."""
        deadline = time.monotonic() + window_s
        delay = 0.2
        while True:
            try:
                session = self.get_session(session_id, wait_for_ready=True)
                return session.last_frame_index if session.HasField("last_frame_index") else None
            except (errors.UnavailableError, errors.DeadlineExceededError):  # restarting
                if time.monotonic() > deadline:
                    raise
                time.sleep(delay)
                delay = min(2 * delay, 2.0)

    # -- fruits -------------------------------------------------------------------------------

    def list_fruits(
        self, session_id: str, *, species: str = "", statuses=(), page_size: int = 0
    ) -> list[mapper_pb2.Fruit]:
        fruits, token = [], ""
        while True:
            page = self._call(
                self._stub.ListFruits,
                mapper_pb2.ListFruitsRequest(
                    session_id=session_id,
                    species=species,
                    statuses=list(statuses),
                    page_size=page_size,
                    page_token=token,
                ),
            )
            fruits += list(page.fruits)
            token = page.next_page_token
            if not token:
                return fruits

    def get_fruit(self, session_id: str, fruit_id: int, *, include_mesh: bool = False):
        request = mapper_pb2.GetFruitRequest(
            session_id=session_id, fruit_id=fruit_id, include_mesh=include_mesh
        )
        return self._call(self._stub.GetFruit, request).fruit

    def export_map(self, session_id: str, export_format=mapper_pb2.EXPORT_FORMAT_ZIP) -> bytes:
        """The whole export (its chunks joined)."""
        request = mapper_pb2.ExportMapRequest(session_id=session_id, format=export_format)
        try:
            responses = self._stub.ExportMap(
                request, timeout=self.timeout_s * 10, metadata=_new_request_id()
            )
            chunks = [r.chunk for r in responses]
        except grpc.RpcError as rpc_error:
            raise domain_error(rpc_error, "mapper") from None
        return b"".join(chunks)

    def watch_fruits(
        self, session_id: str, *, include_existing: bool = False, timeout_s: float | None = None
    ) -> Iterator[mapper_pb2.Fruit]:
        """Each fruit as its completion finishes; ends when the session is closed and done."""
        request = mapper_pb2.WatchFruitsRequest(
            session_id=session_id, include_existing=include_existing
        )
        try:
            responses = self._stub.WatchFruits(
                request, timeout=timeout_s, metadata=_new_request_id()
            )
            for response in responses:
                yield response.fruit
        except grpc.RpcError as rpc_error:
            raise domain_error(rpc_error, "mapper") from None


def _new_request_id() -> tuple[tuple[str, str], ...]:
    """Call metadata with a new request id (the server echoes it and logs it)."""
    return request_id.metadata(request_id.new_request_id())


def _request(session_id: str, frame) -> mapper_pb2.StreamFramesRequest:
    if isinstance(frame, mapper_pb2.StreamFramesRequest):
        frame.session_id = session_id
        return frame
    return mapper_pb2.StreamFramesRequest(session_id=session_id, frame=frame)


def _count(summary: StreamSummary, response) -> None:
    if response.status == mapper_pb2.FRAME_STATUS_INTEGRATED:
        summary.integrated += 1
    elif response.status == mapper_pb2.FRAME_STATUS_DUPLICATE:
        summary.duplicates += 1
    else:
        summary.rejected += 1
        summary.rejections.append((response.frame_index, response.reason, response.message))


def sequence_frames(folder, *, rate_hz: float | None = None, requests: bool = False):
    """`frames(after)` for stream_frames from a sequence folder: its PNGs sent as they are
    (no re-encoding), at `rate_hz` (None: as fast as the stream takes them). With `requests`,
    it yields StreamFramesRequests with the frame built in place: each image is copied once
    into the message (a Frame wrapped later is copied again, about 0.4 ms a 640x480 frame)."""
    from pathlib import Path

    from fruitmap.rpc.arrays import intrinsics_to_proto, se3_to_proto
    from fruitmap.sequence import COLOR_DIR, DEPTH_DIR, INSTANCES_DIR, Sequence, frame_name
    from fruitmap.v1 import common_pb2

    sequence = Sequence(folder)
    camera = sequence.camera
    classes = sequence.instance_classes
    intrinsics = intrinsics_to_proto(camera.K, camera.width, camera.height)

    def png(image: common_pb2.Image, sub: str, index: int) -> None:
        image.encoding = common_pb2.IMAGE_ENCODING_PNG
        image.encoded = (Path(folder) / sub / (frame_name(index) + ".png")).read_bytes()

    def frames(after: int | None):
        start = time.monotonic()
        first = 0 if after is None else after + 1
        for index in range(first, len(sequence)):
            if rate_hz:
                wait = (index - first) / rate_hz - (time.monotonic() - start)
                if wait > 0:
                    time.sleep(wait)
            request = mapper_pb2.StreamFramesRequest()
            frame = request.frame
            frame.index = index
            frame.timestamp_s = float(sequence.timestamps[index])
            frame.intrinsics.CopyFrom(intrinsics)
            frame.t_world_camera.CopyFrom(se3_to_proto(sequence.T_world_camera[index]))
            png(frame.color, COLOR_DIR, index)
            png(frame.depth, DEPTH_DIR, index)
            frame.depth_scale = camera.depth_scale
            png(frame.instances, INSTANCES_DIR, index)
            for label, name in classes.items():
                frame.instance_classes[label] = name
            yield request if requests else frame

    return frames
