"""MapperService through a real server on a free port: sessions, streaming with per-frame
acknowledgements, rejected and duplicate frames, queries, export, watch, checkpoints."""

from __future__ import annotations

import io
import json
import threading
import zipfile

import grpc
import numpy as np
import pytest
from mapper_scenes import Ball, camera_at, render

from fruitmap.clients.mapper_client import MapperClient
from fruitmap.config import MapperSettings
from fruitmap.errors import (
    AlreadyExistsError,
    FailedPreconditionError,
    InvalidArgumentError,
    NotFoundError,
)
from fruitmap.mapper.frame_codec import frame_to_proto
from fruitmap.mapper.server import build_mapper_server
from fruitmap.rpc.arrays import intrinsics_to_proto
from fruitmap.v1 import mapper_pb2

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

BALLS = [Ball((0.0, 0.0, 1.0), 0.04), Ball((0.2, 0.0, 1.0), 0.035)]
XS = np.linspace(-0.35, 0.75, 42)  # both balls pass through the view; the first leaves it


def _frames(xs=XS, start=0):
    return [frame_to_proto(render(BALLS, camera_at(x), start + i)[0]) for i, x in enumerate(xs)]


@pytest.fixture(scope="module")
def frames():
    return _frames()


@pytest.fixture
def server(tmp_path):
    settings = MapperSettings(host="127.0.0.1", port=0, grace_s=1.0, data_dir=str(tmp_path))
    server, servicer = build_mapper_server(settings)
    server.registry = servicer.registry  # for the tests that look inside
    yield server
    server.stop(0)


@pytest.fixture
def client(server):
    with MapperClient(f"127.0.0.1:{server.port}") as client:
        yield client


def _session(client, session_id="robot-1", **settings):
    frame = render(BALLS, camera_at(0.0), 0)[0]
    intrinsics = intrinsics_to_proto(frame.K, frame.depth_m.shape[1], frame.depth_m.shape[0])
    return client.create_session(
        session_id=session_id, robot_id="r", intrinsics=intrinsics, map_settings=settings
    )


def _stream(client, session_id, messages):
    acks = []
    client.stream_frames(session_id, lambda after: iter(messages), on_ack=acks.append)
    return acks


def test_sessions_are_created_listed_isolated_and_closed(client, frames):
    created = _session(client, "a", freeze_after_missed_frames=8)
    assert created.state == mapper_pb2.SESSION_STATE_OPEN and not created.HasField(
        "last_frame_index"
    )
    assert created.map_settings["freeze_after_missed_frames"] == "8"
    _session(client, "b")
    with pytest.raises(AlreadyExistsError):
        _session(client, "a")
    with pytest.raises(InvalidArgumentError) as error:
        _session(client, "no spaces please")
    assert error.value.reason == "BAD_SESSION_ID"
    with pytest.raises(InvalidArgumentError) as error:
        _session(client, "c", fruit_voxel_m="huge")
    assert error.value.reason == "BAD_MAP_SETTING"
    _stream(client, "a", frames[:10])
    a, b = client.get_session("a"), client.get_session("b")
    assert a.frames_integrated == 10 and a.last_frame_index == 9
    assert b.frames_integrated == 0  # the other robot's map is untouched
    assert [s.session_id for s in client.list_sessions()] == ["a", "b"]
    closed = client.close_session("b", wait_for_completion=True)
    assert closed.state == mapper_pb2.SESSION_STATE_CLOSED
    with pytest.raises(FailedPreconditionError):
        client.close_session("b")
    with pytest.raises(FailedPreconditionError) as error:
        _stream(client, "b", frames[:1])
    assert error.value.reason == "SESSION_CLOSED"
    with pytest.raises(NotFoundError) as error:
        client.get_session("zzz")
    assert error.value.reason == "UNKNOWN_SESSION"
    with pytest.raises(NotFoundError):
        _stream(client, "zzz", frames[:1])


def _bad_frames(good: mapper_pb2.Frame) -> dict[str, mapper_pb2.Frame]:
    cases = {}

    def case(name, change):
        message = mapper_pb2.Frame()
        message.CopyFrom(good)
        change(message)
        cases[name] = message

    case("SIZE_MISMATCH", lambda m: m.intrinsics.__setattr__("width", 100))
    case("BAD_IMAGE", lambda m: m.depth.__setattr__("encoded", b"\x89PNG not really"))
    case("NOT_A_ROTATION", lambda m: m.t_world_camera.matrix.__setitem__(0, 3.0))
    case("NON_FINITE", lambda m: m.t_world_camera.matrix.__setitem__(3, float("nan")))
    case("MISSING_CLASS", lambda m: m.instance_classes.clear())
    case(
        "UNKNOWN_CLASS",
        lambda m: m.instance_classes.update(dict.fromkeys(m.instance_classes, "banana")),
    )
    case("BAD_DEPTH_SCALE", lambda m: m.__setattr__("depth_scale", 1.0))  # mm read as metres
    case("MISSING_IMAGE", lambda m: m.ClearField("instances"))
    case("BAD_POSE", lambda m: m.ClearField("t_world_camera"))
    return cases


def test_bad_frames_are_rejected_in_their_acks_and_the_map_is_a_clean_runs(client, frames):
    _session(client, "clean")
    _session(client, "mixed")
    clean = _stream(client, "clean", frames)
    mixed_messages, expected = [], []
    for frame in frames:
        # Frames 2, 8, ..., 26: fruits are in view, so the cases about labels have labels.
        corrupted = frame.index % 6 == 2 and frame.index < 30
        for reason, bad in _bad_frames(frame).items() if corrupted else ():
            mixed_messages.append(bad)
            expected.append((frame.index, reason))
        mixed_messages.append(frame)
    mixed = _stream(client, "mixed", mixed_messages)
    rejected = [(a.frame_index, a.reason) for a in mixed if a.status == 2]
    # A rejected frame's number is then taken by the good frame that follows it: the bad
    # copies go first, so each is rejected, never counted as a duplicate of the good one.
    assert rejected == expected
    assert all(a.message for a in mixed if a.status == 2)
    integrated = [a for a in mixed if a.status == mapper_pb2.FRAME_STATUS_INTEGRATED]
    assert [a.frame_index for a in integrated] == [a.frame_index for a in clean]
    for a, b in zip(integrated, clean, strict=True):
        assert [(x.label, x.fruit_id) for x in a.label_fruits] == [
            (x.label, x.fruit_id) for x in b.label_fruits
        ]
    for session_id in ("clean", "mixed"):
        client.close_session(session_id, wait_for_completion=False)
    pairs = [client.list_fruits(s) for s in ("clean", "mixed")]
    assert len(pairs[0]) == 2
    for a, b in zip(*pairs, strict=True):
        assert (a.fruit_id, a.observations) == (b.fruit_id, b.observations)
        np.testing.assert_array_equal(
            [a.centre.x, a.centre.y, a.centre.z], [b.centre.x, b.centre.y, b.centre.z]
        )
    assert client.get_session("mixed").frames_rejected == len(expected)


def test_duplicates_and_out_of_order_frames_are_acknowledged_not_integrated(client, frames):
    _session(client)
    acks = _stream(client, "robot-1", [frames[0], frames[1], frames[1], frames[0], frames[2]])
    statuses = [(a.frame_index, a.status) for a in acks]
    integrated, duplicate = mapper_pb2.FRAME_STATUS_INTEGRATED, mapper_pb2.FRAME_STATUS_DUPLICATE
    assert statuses == [(0, integrated), (1, integrated), (1, duplicate), (0, duplicate),
                        (2, integrated)]  # fmt: skip
    assert client.get_session("robot-1").frames_integrated == 3


def test_fruits_are_completed_paged_fetched_exported_and_watched(client, frames):
    _session(client)
    watched = []
    watch = threading.Thread(
        target=lambda: watched.extend(client.watch_fruits("robot-1", timeout_s=120))
    )
    watch.start()
    acks = _stream(client, "robot-1", frames)
    assert any(a.new_fruit_ids for a in acks) and any(a.frozen_fruit_ids for a in acks)
    session = client.close_session("robot-1", wait_for_completion=True)
    watch.join(60)
    assert not watch.is_alive()  # the feed ends once the session is closed and done
    assert session.fruits_total == session.fruits_completed == 2
    assert sorted(f.fruit_id for f in watched) == [1, 2]
    assert all(f.status == mapper_pb2.FRUIT_STATUS_COMPLETED for f in watched)

    one_per_page = client.list_fruits("robot-1", page_size=1)
    assert [f.fruit_id for f in one_per_page] == [1, 2]
    page = client._stub.ListFruits(mapper_pb2.ListFruitsRequest(session_id="robot-1", page_size=1))
    assert page.total_size == 2 and page.next_page_token
    failed = client.list_fruits("robot-1", statuses=[mapper_pb2.FRUIT_STATUS_FAILED])
    assert failed == []
    with pytest.raises(InvalidArgumentError):
        client._call(
            client._stub.ListFruits,
            mapper_pb2.ListFruitsRequest(session_id="robot-1", page_token="not-a-token"),
        )

    fruit = client.get_fruit("robot-1", 1, include_mesh=True)
    import trimesh

    mesh = trimesh.load(io.BytesIO(fruit.mesh.ply), file_type="ply", process=False)
    T = np.array(fruit.t_world_object.matrix).reshape(4, 4)
    assert len(mesh.faces) > 100 and np.linalg.norm(T[:3, 3] - BALLS[0].centre) < 0.01
    assert fruit.observations > 3 and 0 < fruit.observed_fraction <= 1
    # The size of the fruit's mesh (docs/completer.md, "Fruit size"): a ball 8 cm across.
    assert fruit.HasField("size") and fruit.size.volume_watertight
    assert 0.04 < fruit.size.equatorial_diameter_m < 0.12 and 0.04 < fruit.size.height_m < 0.12
    assert fruit.size.volume_m3 > 0
    with pytest.raises(NotFoundError):
        client.get_fruit("robot-1", 99)

    archive = zipfile.ZipFile(io.BytesIO(client.export_map("robot-1")))
    names = set(archive.namelist())
    assert {"fruits.json", "background.ply", "tracking.json", "meshes/1.ply"} <= names
    entries = json.loads(archive.read("fruits.json"))
    assert [e["id"] for e in entries] == [1, 2]
    assert entries[0]["size"]["equatorial_diameter_m"] == pytest.approx(
        fruit.size.equatorial_diameter_m
    )
    text = client.export_map("robot-1", mapper_pb2.EXPORT_FORMAT_CSV).decode()
    assert text.splitlines()[0].startswith("id,species,status") and len(text.splitlines()) == 3
    header, first = (line.split(",") for line in text.splitlines()[:2])
    row = dict(zip(header, first, strict=True))
    assert float(row["equatorial_diameter_m"]) == pytest.approx(fruit.size.equatorial_diameter_m)
    assert float(row["volume_m3"]) > 0 and row["mass_kg"] == ""  # no density defined
    # A column either way: empty for a fruit completed by one fit (no pose spread).
    spread = fruit.pose_spread if fruit.HasField("pose_spread") else None
    expected = "" if spread is None else str(spread.axis_determined).lower()
    assert row["axis_determined"] == expected
    chunks = list(
        client._stub.ExportMap(mapper_pb2.ExportMapRequest(session_id="robot-1", format=3))
    )
    assert chunks[0].total_bytes == sum(len(c.chunk) for c in chunks)
    assert all(len(c.chunk) <= 1 << 20 for c in chunks)
    existing = list(client.watch_fruits("robot-1", include_existing=True, timeout_s=30))
    assert sorted(f.fruit_id for f in existing) == [1, 2]


def test_a_restarted_mapper_restores_its_sessions_and_the_robot_resumes(tmp_path, frames):
    settings = MapperSettings(
        host="127.0.0.1", port=0, grace_s=0.5, data_dir=str(tmp_path), checkpoint_every_frames=7
    )
    first, first_servicer = build_mapper_server(settings)
    with MapperClient(f"127.0.0.1:{first.port}") as client:
        _session(client, "kept", freeze_after_missed_frames=8)
        _stream(client, "kept", frames[:17])
    # As a crash: no final checkpoint (the last one was after frame 13).
    first._server.stop(None)
    for session in first_servicer.registry.list():
        session.flush()
        session.mapper.shutdown()
    second, _ = build_mapper_server(settings)
    try:
        with MapperClient(f"127.0.0.1:{second.port}") as client:
            session = client.get_session("kept")
            assert session.last_frame_index == 13 and session.frames_integrated == 14
            assert session.map_settings["freeze_after_missed_frames"] == "8"
            resumed = [f for f in frames if f.index > session.last_frame_index]
            _stream(client, "kept", resumed)
            client.close_session("kept", wait_for_completion=False)
            restored = client.list_fruits("kept")
        with MapperClient(f"127.0.0.1:{second.port}") as client:
            _session(client, "straight", freeze_after_missed_frames=8)
            _stream(client, "straight", frames)
            client.close_session("straight", wait_for_completion=False)
            straight = client.list_fruits("straight")
    finally:
        second.stop(0)
    assert [(f.fruit_id, f.observations) for f in restored] == [
        (f.fruit_id, f.observations) for f in straight
    ]


def test_a_cancelled_stream_leaves_the_session_intact(client, frames):
    _session(client)
    requests = (mapper_pb2.StreamFramesRequest(session_id="robot-1", frame=f) for f in frames)
    call = client._stub.StreamFrames(requests)
    for i, _ in enumerate(call):
        if i == 4:
            call.cancel()
            break
    with pytest.raises(grpc.RpcError):
        next(call)
    last = client.get_session("robot-1").last_frame_index
    assert 4 <= last < len(frames) - 1
    rest = [f for f in frames if f.index > last]
    acks = _stream(client, "robot-1", rest)
    # The frame read ahead when the cancel came may still have been integrated after the
    # GetSession above: resent, it is acknowledged DUPLICATE, never integrated twice.
    statuses = [a.status for a in acks]
    duplicates = statuses.count(mapper_pb2.FRAME_STATUS_DUPLICATE)
    assert (
        duplicates <= 2
        and statuses[:duplicates] == [mapper_pb2.FRAME_STATUS_DUPLICATE] * duplicates
    )
    assert set(statuses[duplicates:]) == {mapper_pb2.FRAME_STATUS_INTEGRATED}
    assert client.get_session("robot-1").frames_integrated == len(frames)


def test_close_with_a_short_deadline_answers_in_time_and_the_session_finishes_later(client, frames):
    _session(client)
    _stream(client, "robot-1", frames)
    # Completions take seconds here; the deadline is shorter: the call answers CLOSING.
    session = client._call(
        client._stub.CloseSession,
        mapper_pb2.CloseSessionRequest(session_id="robot-1", wait_for_completion=True),
        timeout_s=1.0,
    ).session
    assert session.state in (mapper_pb2.SESSION_STATE_CLOSING, mapper_pb2.SESSION_STATE_CLOSED)
    watched = list(client.watch_fruits("robot-1", include_existing=True, timeout_s=120))
    assert client.get_session("robot-1").state == mapper_pb2.SESSION_STATE_CLOSED
    assert sorted(f.fruit_id for f in watched) == [1, 2]


def test_a_watch_ends_at_its_deadline(client):
    _session(client)
    # A watch of a session that never closes ends at its deadline, not later.
    watch = client._stub.WatchFruits(
        mapper_pb2.WatchFruitsRequest(session_id="robot-1"), timeout=0.5
    )
    try:
        assert list(watch) == []
    except grpc.RpcError as error:
        assert error.code() == grpc.StatusCode.DEADLINE_EXCEEDED


def test_a_cancelled_watch_is_dropped_by_the_server(server, client, frames):
    import time as clock

    _session(client)
    hub = server.registry.get("robot-1").watchers
    call = client._stub.WatchFruits(mapper_pb2.WatchFruitsRequest(session_id="robot-1"))
    deadline = clock.monotonic() + 10
    while not hub._watchers and clock.monotonic() < deadline:
        clock.sleep(0.05)
    assert len(hub._watchers) == 1
    call.cancel()
    # The handler sees the cancellation within one poll (0.5 s) and drops its watcher.
    while hub._watchers and clock.monotonic() < deadline:
        clock.sleep(0.05)
    assert not hub._watchers
