"""fruitmap synth: format, geometry of the ground truth, sensor and segmenter models, determinism.

Sequences are kept tiny (a few fruits, 3-14 frames) so the whole file runs in well under a
minute on two cores.
"""

from __future__ import annotations

import hashlib
import json

import cv2
import numpy as np
import pytest
import trimesh

from fruitmap.cli.main import main
from fruitmap.errors import InvalidArgumentError, NotFoundError
from fruitmap.evaluation.metrics import rotation_error_deg
from fruitmap.sequence import Sequence
from fruitmap.synth import segmenter, sensor
from fruitmap.synth.pipeline import D435_COLOR_640x480, SynthConfig, generate_sequence
from fruitmap.synth.scene import Kind

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

QUANTISATION_STD_M = 0.001 / np.sqrt(12.0)  # depth PNGs hold whole millimetres


@pytest.fixture(scope="module")
def pepper(tmp_path_factory):
    out = tmp_path_factory.mktemp("pepper") / "seq"
    generate_sequence(SynthConfig(out=out, n_fruits=6, n_frames=14, seed=11))
    return Sequence(out)


@pytest.fixture(scope="module")
def strawberry(tmp_path_factory):
    out = tmp_path_factory.mktemp("strawberry") / "seq"
    config = SynthConfig(out=out, species="strawberry", n_fruits=5, n_frames=8, seed=5,
                         pose_noise_m_per_m=0.02)  # fmt: skip
    generate_sequence(config)
    return Sequence(out)


def _true_ids(seq: Sequence, index: int) -> np.ndarray:
    path = seq.folder / "groundtruth" / "instances_true" / f"{index:06d}.png"
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def test_folder_follows_the_contract(pepper):
    folder = pepper.folder
    for name in ("camera.json", "poses.txt", "instances.json", "groundtruth/fruits.json"):
        assert (folder / name).is_file(), name
    assert json.loads((folder / "camera.json").read_text()) == D435_COLOR_640x480.to_dict()
    assert len(pepper) == 14
    frame = pepper[0]
    assert frame.color.shape == (480, 640, 3) and frame.color.dtype == np.uint8
    assert frame.instances.dtype == np.uint16 and frame.depth_m.dtype == np.float32
    depth_png = cv2.imread(str(folder / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert depth_png.dtype == np.uint16
    np.testing.assert_allclose(frame.depth_m, depth_png / 1000.0, atol=1e-6)
    assert set(pepper.instance_classes.values()) == {"sweet_pepper"}
    # 15 Hz timestamps; without pose noise the reported poses are the true ones.
    np.testing.assert_allclose(np.diff(pepper.timestamps), 1 / 15.0, atol=1e-6)
    np.testing.assert_allclose(pepper.T_world_camera, pepper.groundtruth.T_world_camera_true)


def test_ground_truth_poses_and_meshes(pepper):
    gt = pepper.groundtruth
    assert len(gt.fruits) == 6
    for fruit in gt.fruits:
        block = fruit.T_world_object[:3, :3]
        R = block / fruit.scale
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) > 0
        np.testing.assert_allclose(fruit.centre, fruit.T_world_object[:3, 3])
        # Peduncle up, tilted 0-45 degrees from the vertical.
        assert rotation_error_deg(fruit.T_world_object, np.eye(4)) <= 45.0 + 1e-6
        # The world-frame mesh, taken back to the object frame, has its box centred at 0.
        mesh = fruit.load_mesh_object_frame()
        np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-6)
        assert mesh.is_watertight
        height = np.ptp(mesh.vertices[:, 2]) * fruit.scale
        assert 0.03 < height < 0.16
    scales = sorted(f.scale for f in gt.fruits)
    assert scales[0] < 0.75 and scales[-1] > 1.1  # a small and a large fruit are in the row


def _raycasting_scene(mesh: trimesh.Trimesh):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
    )
    return scene


def test_fruits_never_overlap_and_some_touch(tmp_path):
    import open3d as o3d

    out = tmp_path / "seq"
    generate_sequence(SynthConfig(out=out, n_fruits=8, n_frames=2, seed=2))
    entries = json.loads((out / "groundtruth" / "fruits.json").read_text())
    meshes = {f.id: f.load_mesh() for f in Sequence(out).groundtruth.fruits}
    scenes = {k: _raycasting_scene(m) for k, m in meshes.items()}
    touching = {(e["id"], other) for e in entries for other in e["touching"]}
    assert touching, "expected at least one touching pair at this seed"
    for a in meshes:
        for b in meshes:
            if a == b:
                continue
            points = o3d.core.Tensor(np.asarray(meshes[b].vertices, np.float32))
            # Open3D: negative inside. No fruit reaches into another beyond the tolerance ...
            gap = scenes[a].compute_signed_distance(points).numpy().min()
            assert gap > -0.001, (a, b, gap)
            if (a, b) in touching:
                assert gap < 0.002, (a, b, gap)  # ... and touching pairs really touch


def _back_projected_residuals(seq: Sequence, poses_true: np.ndarray):
    """Distances of fruit pixels' back-projected depth to that fruit's true mesh, over the
    depth noise model's sigma at each pixel's depth."""
    import open3d as o3d

    K = seq.camera.K
    scenes = {}
    for fruit in seq.groundtruth.fruits:
        mesh = fruit.load_mesh()
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
        )
        scenes[fruit.id] = scene
    residuals, distances = [], []
    for index in range(0, len(seq), 2):
        frame, true_ids = seq[index], _true_ids(seq, index)
        T = poses_true[index]
        for fruit_id in np.unique(true_ids[true_ids > 0]):
            v, u = np.nonzero((true_ids == fruit_id) & (frame.depth_m > 0))
            z = frame.depth_m[v, u].astype(np.float64)
            camera_points = np.stack(
                [(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], 1
            )
            world = camera_points @ T[:3, :3].T + T[:3, 3]
            query = o3d.core.Tensor(world.astype(np.float32))
            d = scenes[int(fruit_id)].compute_distance(query).numpy()
            sigma = np.sqrt(sensor.axial_noise_std_m(z) ** 2 + QUANTISATION_STD_M**2)
            residuals.append(d / sigma)
            distances.append(d)
    return np.concatenate(residuals), np.concatenate(distances)


@pytest.mark.parametrize("which", ["pepper", "strawberry"])
def test_fruit_depth_lies_on_the_true_mesh_within_the_noise_model(which, request):
    seq = request.getfixturevalue(which)
    residuals, distances = _back_projected_residuals(seq, seq.groundtruth.T_world_camera_true)
    assert len(residuals) > 5000
    # Distance to the surface is at most the axial error, whose |N(0, sigma)| has median
    # 0.674 sigma and 95th percentile 1.96 sigma.
    assert np.median(residuals) < 0.72
    assert np.percentile(residuals, 95) < 2.05
    # ... and the noise is really there (not exact depth).
    assert np.median(distances) > 0.0001


def test_instance_labels_agree_with_ground_truth(pepper):
    gt = pepper.groundtruth
    assert len(gt.frame_labels) == len(pepper)
    labels_of_fruit: dict[int, set[int]] = {}
    for index in range(len(pepper)):
        labels, true_ids = pepper[index].instances, _true_ids(pepper, index)
        label_map = gt.frame_labels[index]
        assert set(np.unique(labels[labels > 0]).tolist()) == set(label_map)
        assert set(label_map) <= set(pepper.instance_classes)
        for label, fruit_id in label_map.items():
            mask = labels == label
            if fruit_id is None:
                assert np.mean(true_ids[mask] > 0) < 0.5  # a blob on leaves, not a fruit
                continue
            labels_of_fruit.setdefault(fruit_id, set()).add(label)
            truth = true_ids == fruit_id
            # Boundaries are eroded / dilated by up to 2 px: most of the mask is the fruit.
            assert np.mean(truth[mask]) > 0.5
            if truth.sum() > 500:
                iou = (mask & truth).sum() / (mask | truth).sum()
                assert iou > 0.6
    # Labels are per frame: a fruit seen in several frames does not keep one label.
    assert any(len(labels) > 1 for labels in labels_of_fruit.values())


def test_pose_noise_keeps_true_poses_apart(strawberry):
    reported = strawberry.T_world_camera
    true = strawberry.groundtruth.T_world_camera_true
    np.testing.assert_allclose(reported[0], true[0])
    assert np.linalg.norm(reported[-1, :3, 3] - true[-1, :3, 3]) > 1e-5
    # The true camera drives along +x at 0.1-0.3 m/s, 0.32-0.45 m (strawberry) from the fruits
    # hanging at y = -0.15, give or take the wobble.
    speed = np.diff(true[:, 0, 3]) * 15.0
    assert np.all((speed > 0.1 - 1e-9) & (speed < 0.3 + 1e-9))
    distance = -0.15 - true[:, 1, 3]
    assert np.all((distance > 0.28) & (distance < 0.5))
    assert set(strawberry.instance_classes.values()) <= {"strawberry"}
    heights = [np.ptp(f.load_mesh_object_frame().vertices[:, 2]) * f.scale
               for f in strawberry.groundtruth.fruits]  # fmt: skip
    assert min(heights) > 0.01 and max(heights) < 0.065


def _digest(folder) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_deterministic_by_seed(tmp_path):
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        generate_sequence(SynthConfig(out=tmp_path / name, n_fruits=2, n_frames=3, seed=seed))
    a, b, c = (_digest(tmp_path / name) for name in "abc")
    assert a == b
    assert a != c


def test_user_meshes_are_used_as_given(tmp_path):
    mesh_dir = tmp_path / "meshes"
    mesh_dir.mkdir()
    given = []
    for i, radii in enumerate([(0.03, 0.035, 0.045), (0.025, 0.03, 0.04)]):
        mesh = trimesh.creation.icosphere(subdivisions=3)
        mesh.apply_scale(radii)
        mesh.export(mesh_dir / f"fruit_{i}.ply")
        given.append(mesh)
    out = tmp_path / "seq"
    code = main(["synth", "--out", str(out), "--fruits", "3", "--frames", "2",
                 "--fruit-meshes", str(mesh_dir), "--seed", "1"])  # fmt: skip
    assert code == 0
    fruits = Sequence(out).groundtruth.fruits
    for index, fruit in enumerate(fruits):
        object_mesh = fruit.load_mesh_object_frame()
        expected = given[index % 2].vertices * 1.0
        np.testing.assert_allclose(object_mesh.vertices, expected, atol=1e-6)
        assert (
            "fruit_"
            in json.loads((out / "groundtruth" / "fruits.json").read_text())[index]["source"]
        )


def test_bad_arguments_raise_clear_errors(tmp_path, capsys):
    with pytest.raises(NotFoundError, match="known"):
        generate_sequence(SynthConfig(out=tmp_path / "x", species="banana", n_frames=1))
    with pytest.raises(InvalidArgumentError, match="frames"):
        generate_sequence(SynthConfig(out=tmp_path / "x", n_frames=0))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InvalidArgumentError, match="no mesh files"):
        generate_sequence(SynthConfig(out=tmp_path / "x", n_frames=1, fruit_meshes=empty))
    off_centre = tmp_path / "off"
    off_centre.mkdir()
    trimesh.creation.icosphere(radius=0.03).apply_translation([0.1, 0, 0]).export(
        off_centre / "a.ply"
    )
    with pytest.raises(InvalidArgumentError, match="object frame"):
        generate_sequence(SynthConfig(out=tmp_path / "x", n_frames=1, fruit_meshes=off_centre))
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "keep.txt").write_text("mine")
    assert main(["synth", "--out", str(occupied), "--frames", "1", "--fruits", "1"]) == 1
    assert "not empty" in capsys.readouterr().err
    assert main(["synth", "--out", str(occupied), "--frames", "1", "--overwrite"]) == 1
    assert (occupied / "keep.txt").is_file()  # never deletes what is not a sequence


def test_axial_noise_model_matches_a_d435():
    sigma = sensor.axial_noise_std_m(np.array([0.4, 0.5, 1.0]))
    np.testing.assert_allclose(sigma * 1000, [0.668, 1.044, 4.178], rtol=0.01)
    rng = np.random.default_rng(0)
    flat = np.full((200, 300), 0.5, np.float32)
    noisy = sensor.apply_depth_noise(flat, rng, np.ones_like(flat))
    kept = noisy[noisy > 0]
    assert len(kept) / flat.size > 0.99  # only speckles on a flat frontal wall
    assert np.std(kept - 0.5) == pytest.approx(sigma[1], rel=0.05)


def test_depth_dropouts_range_grazing_and_stereo_shadow():
    rng = np.random.default_rng(1)
    depth = np.full((50, 200), 1.0, np.float32)
    depth[:, 100:] = 0.5  # a near surface on the right half
    depth[0, :5] = 0.2  # too close
    depth[1, :5] = 3.5  # too far
    cos = np.ones_like(depth)
    cos[10:12] = 0.05  # grazing
    noisy = sensor.apply_depth_noise(depth, rng, cos)
    assert np.all(noisy[0, :5] == 0) and np.all(noisy[1, :5] == 0)
    assert np.all(noisy[10:12] == 0)
    # Shadow: disparity 383*0.05*(1/0.5 - 1/1) = 19 px of background left of the edge.
    shadow = sensor.stereo_shadow_mask(depth[20:30].copy())
    assert np.all(shadow[:, 82:100]) and not shadow[:, :80].any() and not shadow[:, 100:].any()


def test_segmenter_model_labels():
    rng = np.random.default_rng(3)
    true_ids = np.zeros((120, 160), np.uint16)
    true_ids[20:60, 20:60] = 4
    true_ids[70:110, 90:140] = 9
    true_ids[5:9, 150:154] = 2  # 16 px: below min_pixels, never detected
    kinds = np.full(true_ids.shape, int(Kind.LEAF), np.uint8)
    kinds[true_ids > 0] = int(Kind.FRUIT)
    depth = np.ones(true_ids.shape, np.float32)
    exact = segmenter.SegmenterModel(
        miss_probability=0.0, small_area_px=1e-9, boundary_px=(0,), boundary_weights=(1.0,),
        false_positives_per_frame=0.0,
    )  # fmt: skip
    labels, label_map = segmenter.segment(true_ids, kinds, depth, rng, exact)
    assert sorted(label_map.values()) == [4, 9]
    for label, fruit_id in label_map.items():
        np.testing.assert_array_equal(labels == label, true_ids == fruit_id)
    noisy = segmenter.SegmenterModel(false_positives_per_frame=3.0)
    seen_fp = seen_changed = False
    for _ in range(20):
        labels, label_map = segmenter.segment(true_ids, kinds, depth, rng, noisy)
        seen_fp |= None in label_map.values()
        for label, fruit_id in label_map.items():
            if fruit_id is not None:
                diff = np.sum((labels == label) != (true_ids == fruit_id))
                seen_changed |= diff > 0
                assert diff < 0.35 * np.sum(true_ids == fruit_id)
    assert seen_fp and seen_changed


def test_montage_picture(pepper, tmp_path):
    out = tmp_path / "montage.png"
    assert main(["montage", "--dataset", str(pepper.folder), "--out", str(out), "--frames", "2",
                 "--scale", "0.5"]) == 0  # fmt: skip
    image = cv2.imread(str(out))
    # Two rows of RGB | depth | instances with 6 px gaps, halved.
    assert image.shape[:2] == (round((2 * 480 + 6) / 2), round((3 * 640 + 12) / 2))
