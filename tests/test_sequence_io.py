"""Sequence folder I/O: camera.json, TUM poses and frames round-trip; bad folders fail clearly."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fruitmap import sequence
from fruitmap.errors import InvalidArgumentError


def _random_poses(n: int, rng: np.random.Generator) -> np.ndarray:
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    poses[:, :3, 3] = rng.uniform(-3, 3, size=(n, 3))
    return poses


def _write_sequence(folder, n_frames=3, rng=None):
    rng = rng or np.random.default_rng(0)
    camera = sequence.CameraIntrinsics(64, 48, 61.5, 61.0, 31.7, 23.9)
    sequence.write_camera(folder / "camera.json", camera)
    timestamps = np.arange(n_frames) / 15.0
    poses = _random_poses(n_frames, rng)
    sequence.write_tum_poses(folder / "poses.txt", timestamps, poses)
    sequence.write_instance_classes(
        folder / "instances.json", {1: "sweet_pepper", 2: "sweet_pepper"}
    )
    frames = []
    for i in range(n_frames):
        color = rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
        depth = rng.uniform(0.3, 3.0, size=(48, 64)).astype(np.float32)
        depth[0, :5] = 0.0
        instances = rng.integers(0, 3, size=(48, 64)).astype(np.uint16)
        sequence.write_frame_images(folder, i, color, depth, instances)
        frames.append((color, depth, instances))
    return camera, timestamps, poses, frames


def test_camera_round_trip(tmp_path):
    camera = sequence.CameraIntrinsics(640, 480, 615.0, 615.5, 319.5, 239.5, 1000.0)
    sequence.write_camera(tmp_path / "camera.json", camera)
    assert sequence.read_camera(tmp_path / "camera.json") == camera
    assert set(json.loads((tmp_path / "camera.json").read_text())) == {
        "width", "height", "fx", "fy", "cx", "cy", "depth_scale",
    }  # fmt: skip
    np.testing.assert_allclose(camera.K, [[615.0, 0, 319.5], [0, 615.5, 239.5], [0, 0, 1]])


def test_tum_round_trip(tmp_path):
    rng = np.random.default_rng(4)
    poses = _random_poses(20, rng)
    timestamps = 1_700_000_000.0 + np.arange(20) / 15.0
    sequence.write_tum_poses(tmp_path / "poses.txt", timestamps, poses)
    first = (tmp_path / "poses.txt").read_text().splitlines()[0].split()
    assert len(first) == 8
    # TUM order: translation then quaternion x y z w.
    np.testing.assert_allclose([float(v) for v in first[1:4]], poses[0, :3, 3], atol=1e-8)
    q = Rotation.from_matrix(poses[0, :3, :3]).as_quat()
    assert np.allclose([float(v) for v in first[4:]], q, atol=1e-8) or np.allclose(
        [float(v) for v in first[4:]], -q, atol=1e-8
    )
    read_timestamps, read_poses = sequence.read_tum_poses(tmp_path / "poses.txt")
    np.testing.assert_allclose(read_timestamps, timestamps, atol=1e-6)
    np.testing.assert_allclose(read_poses, poses, atol=1e-7)


def test_sequence_reads_back_frames(tmp_path):
    camera, timestamps, poses, frames = _write_sequence(tmp_path)
    seq = sequence.Sequence(tmp_path)
    assert len(seq) == 3 and seq.camera == camera
    assert seq.instance_classes == {1: "sweet_pepper", 2: "sweet_pepper"}
    assert seq.groundtruth is None
    for i, (color, depth, instances) in enumerate(frames):
        frame = seq[i]
        assert frame.index == i and frame.timestamp == pytest.approx(timestamps[i], abs=1e-6)
        np.testing.assert_array_equal(frame.color, color)
        assert frame.depth_m.dtype == np.float32
        np.testing.assert_allclose(frame.depth_m, depth, atol=0.0005 + 1e-6)
        assert np.all(frame.depth_m[0, :5] == 0)
        np.testing.assert_array_equal(frame.instances, instances)
        np.testing.assert_allclose(frame.T_world_camera, poses[i], atol=1e-7)
    assert seq[-1].index == 2
    with pytest.raises(IndexError):
        seq[3]


def test_groundtruth_paths_resolved(tmp_path):
    _write_sequence(tmp_path, n_frames=1)
    gt = tmp_path / "groundtruth"
    (gt / "meshes").mkdir(parents=True)
    (gt / "meshes" / "1.ply").write_text("ply\n")
    T = np.diag([1.1, 1.1, 1.1, 1.0])
    T[:3, 3] = [1.0, 0.2, 0.9]
    entry = {"id": 1, "species": "sweet_pepper", "T_world_object": T.tolist(), "scale": 1.1,
             "mesh": "meshes/1.ply", "centre": [1.0, 0.2, 0.9], "visible_frames": [0]}  # fmt: skip
    (gt / "fruits.json").write_text(json.dumps([entry]))
    (gt / "frame_labels.json").write_text(json.dumps([{"1": 1, "2": None}]))
    truth = sequence.Sequence(tmp_path).groundtruth
    fruit = truth.fruit(1)
    assert fruit.mesh_path == gt / "meshes" / "1.ply" and fruit.mesh_path.is_file()
    np.testing.assert_allclose(fruit.T_world_object, T)
    assert truth.frame_labels == [{1: 1, 2: None}]
    assert truth.T_world_camera_true is None


@pytest.mark.parametrize(
    ("broken", "named"),
    [
        (lambda f: (f / "camera.json").unlink(), "camera.json"),
        (lambda f: (f / "camera.json").write_text("{"), "camera.json"),
        (lambda f: (f / "camera.json").write_text('{"width": 64}'), "camera.json"),
        (lambda f: (f / "camera.json").write_text(
            '{"width": 64, "height": 48, "fx": -1, "fy": 1, "cx": 1, "cy": 1}'), "camera.json"),
        (lambda f: (f / "poses.txt").write_text("0 1 2 3\n"), "poses.txt"),
        (lambda f: (f / "poses.txt").write_text("0 1 2 3 0 0 0 2\n" * 3), "poses.txt"),
        (lambda f: (f / "instances.json").write_text('{"a": {"class": "x"}}'), "instances.json"),
        (lambda f: (f / "depth" / "000001.png").unlink(), "depth"),
    ],
)  # fmt: skip
def test_bad_folders_name_the_file(tmp_path, broken, named):
    _write_sequence(tmp_path)
    broken(tmp_path)
    with pytest.raises(InvalidArgumentError) as info:
        sequence.Sequence(tmp_path)
    assert named in info.value.message


def test_missing_folder_and_corrupt_frame(tmp_path):
    with pytest.raises(InvalidArgumentError, match="not a sequence folder"):
        sequence.Sequence(tmp_path / "nope")
    _write_sequence(tmp_path)
    (tmp_path / "color" / "000001.png").write_bytes(b"not a png")
    seq = sequence.Sequence(tmp_path)
    with pytest.raises(InvalidArgumentError, match=r"000001\.png"):
        seq[1]
