"""The mapper core: fusion of a known scene, tracking through misses, touching fruits, false
positives, re-association after a freeze, completion hand-off, and every rejected frame."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest
from mapper_scenes import Ball, camera_at, render

from fruitmap.completer.types import CompletionInput
from fruitmap.errors import InvalidArgumentError
from fruitmap.mapper.map.fruit_submap import FruitStatus
from fruitmap.mapper.mapper import Mapper
from fruitmap.mapper.settings import MapSettings

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


class RecordingCompleter:
    """Runs the real in-process completer and keeps every request it was given."""

    def __init__(self):
        from fruitmap.mapper.completers import InProcessCompleter

        self._inner = InProcessCompleter()
        self.requests: list[CompletionInput] = []
        self._lock = threading.Lock()

    def complete(self, inp):
        with self._lock:
            self.requests.append(inp)
        return self._inner.complete(inp)

    def close(self):
        pass


def _pass(mapper, balls, xs, start_index=0, **render_args):
    reports = []
    for offset, x in enumerate(xs):
        frame, labels = render(balls, camera_at(x), start_index + offset, **render_args)
        reports.append((mapper.integrate(frame), labels))
    return reports


def test_a_known_scene_is_fused_within_a_voxel():
    ball = Ball((0.0, 0.0, 1.0))
    mapper = Mapper(MapSettings())
    _pass(mapper, [ball], np.linspace(-0.1, 0.1, 8))
    mapper.close(wait=False)
    (fruit,) = mapper.fruits()
    surface = fruit.surface()
    radial = np.linalg.norm(surface - ball.centre, axis=1) - ball.radius
    assert len(surface) > 300 and np.abs(radial).max() <= 0.003  # one 3 mm voxel
    vertices, faces, colors = mapper.map.background.mesh()
    on_wall = np.abs(vertices[:, 1] - 0.3) <= 0.01  # one 1 cm voxel
    assert len(faces) > 100 and on_wall.mean() > 0.95
    # The fruit's pixels stayed out of the background: nothing of it at the ball's depth.
    assert np.all(np.linalg.norm(vertices - ball.centre, axis=1) > ball.radius - 0.01)
    assert colors is not None and colors[on_wall].mean(axis=0)[1] > 120  # the wall is green


def test_a_fruit_missed_for_a_few_frames_keeps_its_id():
    balls = [Ball((0.0, 0.0, 1.0))]
    mapper = Mapper()
    xs = np.linspace(-0.15, 0.15, 24)
    seen = _pass(mapper, balls, xs[:8])
    missed = _pass(mapper, balls, xs[8:14], start_index=8, detected=set())  # 6 < G = 10
    again = _pass(mapper, balls, xs[14:], start_index=14)
    (fruit,) = mapper.fruits()
    assert fruit.status is FruitStatus.TRACKING
    assert fruit.sightings == 8 + 10
    assert all(report.fruit_of_label == {} for report, _ in missed)
    for report, labels in again:
        assert report.fruit_of_label == {labels[0]: fruit.fruit_id}
    assert seen[-1][0].fruit_of_label == {seen[-1][1][0]: fruit.fruit_id}


def test_two_touching_fruits_stay_two():
    balls = [Ball((-0.04, 0.0, 1.0)), Ball((0.04, 0.0, 1.0))]
    mapper = Mapper()
    reports = _pass(mapper, balls, np.linspace(-0.1, 0.1, 16))
    fruits = mapper.fruits()
    assert len(fruits) == 2
    for fruit in fruits:
        centre = fruit.centre()
        nearest = min(range(2), key=lambda i: np.linalg.norm(centre - balls[i].centre))
        # Every point of a fruit's surface is on its own ball (none from the neighbour).
        radial = np.linalg.norm(fruit.surface() - balls[nearest].centre, axis=1) - 0.04
        assert np.abs(radial).max() <= 0.004
    # Each frame's two labels went to two different fruits, the same two every frame.
    final, labels = reports[-1]
    ids = {final.fruit_of_label[labels[0]], final.fruit_of_label[labels[1]]}
    assert ids == {f.fruit_id for f in fruits}


def test_a_false_positive_blob_seen_once_never_becomes_a_fruit():
    balls = [Ball((0.0, 0.0, 1.0))]
    mapper = Mapper()
    xs = np.linspace(-0.1, 0.1, 14)
    _pass(mapper, balls, xs[:5])
    # A 30 px radius blob (2800 px, well above the 400 px a new submap needs) on the wall.
    _pass(mapper, balls, xs[5:6], start_index=5, blob=(40, 60, 30))
    _pass(mapper, balls, xs[6:], start_index=6)
    mapper.close(wait=False)
    assert len(mapper.fruits()) == 1
    assert mapper.map.discarded_candidates == 1


def test_a_frozen_fruit_seen_again_is_not_duplicated_and_is_completed_again():
    balls = [Ball((0.0, 0.0, 1.0), 0.04), Ball((0.5, 0.0, 1.0), 0.035)]
    completer = RecordingCompleter()
    mapper = Mapper(completer=completer)
    there = np.linspace(-0.3, 0.95, 40)  # the first ball leaves the view at x ~ 0.28
    _pass(mapper, balls, there)
    first = mapper.map.fruit(1)
    assert first.status is not FruitStatus.TRACKING  # frozen, handed to the completer
    sightings_first_pass = first.sightings
    back = there[::-1]
    _pass(mapper, balls, back, start_index=len(there))
    assert mapper.close(wait=True, timeout_s=120)
    mapper.shutdown()
    fruits = mapper.fruits()
    assert len(fruits) == 2
    first = mapper.map.fruit(1)
    assert first.sightings > sightings_first_pass  # integrated on the way back too
    assert first.status in (FruitStatus.COMPLETED, FruitStatus.IMPLAUSIBLE)
    assert first.result_generation == first.generation
    # Frozen on the way there and again at the end; the last request was built from
    # everything both passes integrated.
    requests = [
        r
        for r in completer.requests
        if np.linalg.norm(r.points_world.mean(axis=0) - balls[0].centre) < 0.05
    ]
    assert len(requests) >= 1
    assert len(requests[-1].points_world) == len(first.surface())
    frames = {record.frame_index for record in first.observations}
    assert min(frames) < len(there) <= max(frames)
    centre = first.result.T_world_object[:3, 3]
    assert np.linalg.norm(centre - balls[0].centre) < 0.01


def test_completion_never_blocks_ingest_and_close_completes_everything():
    balls = [Ball((0.0, 0.0, 1.0))]
    gate = threading.Event()

    class GatedCompleter(RecordingCompleter):
        def complete(self, inp):
            gate.wait(30)
            return super().complete(inp)

    mapper = Mapper(completer=GatedCompleter())
    _pass(mapper, balls, np.linspace(-0.3, 0.9, 40))  # frozen mid-way: the completer waits
    (fruit,) = mapper.fruits()
    assert fruit.status in (FruitStatus.FROZEN, FruitStatus.COMPLETING)
    assert mapper.pending_completions == 1
    gate.set()
    assert mapper.close(wait=True, timeout_s=120)
    mapper.shutdown()
    assert fruit.status in (FruitStatus.COMPLETED, FruitStatus.IMPLAUSIBLE)
    assert fruit.result is not None and len(fruit.result.faces) > 0


def _good_frame():
    return render([Ball((0.0, 0.0, 1.0))], camera_at(0.0), 0)[0]


def _frame_with(name):
    frame = _good_frame()
    if name == "depth_size":
        return dataclasses.replace(frame, depth_m=frame.depth_m[:, :-1])
    if name == "color_size":
        return dataclasses.replace(frame, color=frame.color[:-2])
    if name == "nan_pose":
        T = frame.T_world_camera.copy()
        T[0, 3] = np.nan
        return dataclasses.replace(frame, T_world_camera=T)
    if name == "scaled_pose":
        T = frame.T_world_camera.copy()
        T[:3, :3] *= 1.2
        return dataclasses.replace(frame, T_world_camera=T)
    if name == "depth_in_mm":
        return dataclasses.replace(frame, depth_m=frame.depth_m * 1000.0)
    if name == "negative_depth":
        return dataclasses.replace(frame, depth_m=-frame.depth_m)
    if name == "label_without_class":
        return dataclasses.replace(frame, instance_classes={})
    if name == "unknown_class":
        return dataclasses.replace(
            frame, instance_classes=dict.fromkeys(frame.instance_classes, "banana")
        )
    if name == "bad_intrinsics":
        K = frame.K.copy()
        K[0, 0] = 0.0
        return dataclasses.replace(frame, K=K)
    raise AssertionError(name)


BAD_FRAMES = [
    ("depth_size", "SIZE_MISMATCH"),
    ("color_size", "SIZE_MISMATCH"),
    ("nan_pose", "BAD_POSE"),
    ("scaled_pose", "BAD_POSE"),
    ("depth_in_mm", "BAD_DEPTH_SCALE"),
    ("negative_depth", "BAD_DEPTH"),
    ("label_without_class", "MISSING_CLASS"),
    ("unknown_class", "UNKNOWN_CLASS"),
    ("bad_intrinsics", "BAD_INTRINSICS"),
]


@pytest.mark.parametrize(("case", "reason"), BAD_FRAMES, ids=[c for c, _ in BAD_FRAMES])
def test_a_bad_frame_is_rejected_with_its_reason_and_changes_nothing(case, reason):
    balls = [Ball((0.0, 0.0, 1.0))]
    mapper = Mapper()
    _pass(mapper, balls, np.linspace(-0.05, 0.05, 4))
    before = (mapper.frames_integrated, mapper.map.background.block_count())
    submaps = {i: (s.sightings, len(s.surface())) for i, s in mapper.map.submaps.items()}
    with pytest.raises(InvalidArgumentError) as error:
        mapper.integrate(_frame_with(case))
    assert error.value.reason == reason, error.value.message
    assert (mapper.frames_integrated, mapper.map.background.block_count()) == before
    assert {i: (s.sightings, len(s.surface())) for i, s in mapper.map.submaps.items()} == submaps
    # The next good frame is integrated as usual.
    frame, _ = render(balls, camera_at(0.06), 10)
    mapper.integrate(frame)
    assert mapper.frames_integrated == before[0] + 1


def test_views_spread_over_directions_and_skip_slivers_cut_by_the_border():
    from fruitmap.completer.types import ViewObservation
    from fruitmap.mapper.map.observations import ObservationRecord, select_views

    def record(index, x, pixels, cut=False):
        T = np.eye(4)
        T[:3, 3] = [x, -0.5, 1.0]
        view = ViewObservation(np.eye(3), T, np.zeros((2, 2), np.float32), np.ones((2, 2), bool))
        return ObservationRecord(index, view, pixels, cut)

    centre = np.array([0.0, 0.0, 1.0])
    records = [record(i, -0.3 + 0.05 * i, 5000 + 100 * i) for i in range(13)]
    records[0] = record(0, -0.3, 900, cut=True)  # entering the image: a cut sliver
    chosen = select_views(records, centre, 3, pool_factor=5)
    assert [r.frame_index for r in chosen] == sorted(r.frame_index for r in chosen)
    assert 0 not in [r.frame_index for r in chosen]
    # The farthest directions first: the two ends of what is left, and one between them.
    assert chosen[0].frame_index == 1 and chosen[-1].frame_index == 12
    # With too few whole masks the slivers are used rather than nothing.
    assert len(select_views(records[:2], centre, 3)) == 2


def test_a_fruit_whose_request_cannot_be_built_fails_and_the_others_complete(monkeypatch):
    balls = [Ball((0.0, 0.0, 1.0)), Ball((0.2, 0.0, 1.0), 0.035)]
    mapper = Mapper(completer=RecordingCompleter())
    original = Mapper.completion_input

    def failing_for_the_first(self, submap):
        if submap.fruit_id == 1:
            raise RuntimeError("no surface")
        return original(self, submap)

    monkeypatch.setattr(Mapper, "completion_input", failing_for_the_first)
    _pass(mapper, balls, np.linspace(-0.3, 0.3, 24))
    assert mapper.close(wait=True, timeout_s=120)
    mapper.shutdown()
    first, second = mapper.fruits()
    assert first.status is FruitStatus.FAILED and "no surface" in first.status_message
    assert second.status in (FruitStatus.COMPLETED, FruitStatus.IMPLAUSIBLE)
