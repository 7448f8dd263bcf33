"""TsdfVolume on scenes rendered with exact depth: accuracy, coverage, crops, range, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest

from fruitmap.errors import InvalidArgumentError
from fruitmap.geometry.camera import look_at, pixel_directions
from fruitmap.geometry.sphere_points import fibonacci_directions
from fruitmap.mapper.map import tsdf_volume
from fruitmap.mapper.map.tsdf_volume import TsdfVolume

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

WIDTH, HEIGHT = 640, 480
K = np.array([[615.0, 0.0, 320.5], [0.0, 615.0, 239.5], [0.0, 0.0, 1.0]])
SPHERE_CENTRE = np.array([0.1, 0.6, 0.8])
SPHERE_RADIUS = 0.04


def _world_rays(K: np.ndarray, T_world_camera: np.ndarray, shape=(HEIGHT, WIDTH)):
    """Camera origin and (H, W, 3) world directions with camera z = 1 through pixel centres."""
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]]
    return T_world_camera[:3, 3], pixel_directions(K, u, v) @ T_world_camera[:3, :3].T


def _sphere_depth(K, T_world_camera, centre=SPHERE_CENTRE, radius=SPHERE_RADIUS, shape=None):
    """Exact z-depth of a sphere (0 where a ray misses it), by ray-sphere intersection."""
    origin, d = _world_rays(K, T_world_camera, shape or (HEIGHT, WIDTH))
    oc = origin - centre
    a = np.einsum("hwi,hwi->hw", d, d)
    b = 2.0 * np.einsum("hwi,i->hw", d, oc)
    c = oc @ oc - radius**2
    disc = b * b - 4 * a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    # t multiplies a direction whose camera z is 1, so t is the z-depth.
    return np.where((disc >= 0) & (t > 0), t, 0.0).astype(np.float32)


def _plane_depth(K, T_world_camera, point, normal, shape=None):
    """Exact z-depth of an infinite plane (0 behind the camera), by ray-plane intersection."""
    origin, d = _world_rays(K, T_world_camera, shape or (HEIGHT, WIDTH))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((np.asarray(point) - origin) @ normal) / (d @ normal)
    return np.where(np.isfinite(t) & (t > 0), t, 0.0).astype(np.float32)


def _ring_of_cameras(count: int, distance: float = 0.6) -> list[np.ndarray]:
    """T_world_camera of cameras all around the sphere, alternately 25 deg above and below."""
    poses = []
    for k in range(count):
        azimuth = 2 * np.pi * k / count
        elevation = np.radians(25.0 if k % 2 else -25.0)
        offset = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        poses.append(look_at(SPHERE_CENTRE + distance * offset, SPHERE_CENTRE))
    return poses


def _sphere_volume(count: int = 10) -> tuple[TsdfVolume, list[np.ndarray]]:
    volume = TsdfVolume(voxel_m=0.003, with_color=False, initial_blocks=16)
    poses = _ring_of_cameras(count)
    for T_world_camera in poses:
        volume.integrate(_sphere_depth(K, T_world_camera), K, T_world_camera)
    return volume, poses


@pytest.fixture(scope="module")
def sphere():
    return _sphere_volume()


def _nearest_distances(queries: np.ndarray, points: np.ndarray) -> np.ndarray:
    from scipy.spatial import cKDTree

    return cKDTree(points).query(queries)[0]


# -- (a) a sphere from cameras all around ------------------------------------------------------


def test_sphere_surface_lies_within_one_voxel_and_is_unbiased(sphere):
    volume, _ = sphere
    points = volume.surface_points()
    assert points.shape[1] == 3 and points.dtype == np.float64 and len(points) > 2000
    radial_error = np.linalg.norm(points - SPHERE_CENTRE, axis=1) - SPHERE_RADIUS
    assert np.abs(radial_error).max() <= 0.003
    # Least-squares sphere: a half-pixel slip in the depth lookup moved its centre by ~0.6 mm.
    A = np.hstack([2 * points, np.ones((len(points), 1))])
    solution = np.linalg.lstsq(A, (points**2).sum(axis=1), rcond=None)[0]
    centre = solution[:3]
    radius = np.sqrt(solution[3] + centre @ centre)
    assert np.linalg.norm(centre - SPHERE_CENTRE) < 3e-4
    assert abs(radius - SPHERE_RADIUS) < 5e-4


def test_sphere_points_cover_every_part_that_cameras_saw(sphere):
    volume, poses = sphere
    points = volume.surface_points()
    normals = fibonacci_directions(600)
    on_sphere = SPHERE_CENTRE + SPHERE_RADIUS * normals
    # Seen well: within 60 deg of the line of sight of at least two cameras.
    to_cameras = np.stack([T[:3, 3] for T in poses])[None, :, :] - on_sphere[:, None, :]
    to_cameras /= np.linalg.norm(to_cameras, axis=2, keepdims=True)
    seen = (np.einsum("pi,pci->pc", normals, to_cameras) > np.cos(np.radians(60))).sum(1) >= 2
    assert seen.mean() > 0.6
    assert _nearest_distances(on_sphere[seen], points).max() < 0.004


def test_mesh_lies_on_the_sphere_and_is_canonical(sphere):
    volume, _ = sphere
    vertices, faces, colors = volume.mesh()
    assert colors is None and faces.dtype == np.int32 and len(faces) > 1000
    assert faces.min() >= 0 and faces.max() < len(vertices)
    assert np.abs(np.linalg.norm(vertices - SPHERE_CENTRE, axis=1) - SPHERE_RADIUS).max() <= 0.003
    again = volume.mesh()
    np.testing.assert_array_equal(again[0], vertices)
    np.testing.assert_array_equal(again[1], faces)


def test_surface_points_subsample_is_a_seeded_subset(sphere):
    volume, _ = sphere
    points = volume.surface_points()
    subset = volume.surface_points(max_points=100, rng=7)
    assert subset.shape == (100, 3)
    np.testing.assert_array_equal(subset, volume.surface_points(max_points=100, rng=7))
    assert _nearest_distances(subset, points).max() == 0.0


# -- (b) a plane with colour at 1 cm -----------------------------------------------------------


def test_plane_with_colour_at_one_centimetre():
    volume = TsdfVolume(voxel_m=0.01, with_color=True)
    normal = np.array([0.0, -np.cos(np.radians(20)), np.sin(np.radians(20))])
    on_plane = np.array([0.0, 0.9, 1.0])
    red, blue = np.array([200, 30, 20], np.uint8), np.array([10, 40, 220], np.uint8)
    for dx in (-0.05, 0.0, 0.05):
        T_world_camera = look_at(np.array([dx, 0.0, 1.1]), np.array([dx, 1.0, 1.0]))
        depth = _plane_depth(K, T_world_camera, on_plane, normal)
        # Colour by world x of the seen point: red left of x = 0, blue right of it.
        origin, rays = _world_rays(K, T_world_camera)
        world_x = origin[0] + depth * rays[..., 0]
        color = np.where((world_x < 0)[..., None], red, blue).astype(np.uint8)
        volume.integrate(depth, K, T_world_camera, color)
    points = volume.surface_points()
    assert len(points) > 1000
    assert np.abs((points - on_plane) @ normal).max() <= 0.01
    vertices, faces, colors = volume.mesh()
    assert colors.dtype == np.uint8 and colors.shape == vertices.shape and len(faces) > 1000
    assert np.abs((vertices - on_plane) @ normal).max() <= 0.01
    left, right = vertices[:, 0] < -0.03, vertices[:, 0] > 0.03
    assert left.sum() > 100 and right.sum() > 100
    assert np.abs(colors[left].astype(int) - red).max() <= 2
    assert np.abs(colors[right].astype(int) - blue).max() <= 2


# -- (c) a crop with shifted intrinsics ---------------------------------------------------------


def test_crop_with_shifted_intrinsics_integrates_the_full_frame_surface():
    T_world_camera = look_at(SPHERE_CENTRE + np.array([0.2, -0.55, 0.1]), SPHERE_CENTRE)
    full = _sphere_depth(K, T_world_camera)
    v, u = np.nonzero(full)
    # An odd origin, so that an off-by-one or half-pixel slip would show.
    x0, y0 = int(u.min()) - 7, int(v.min()) - 5
    x1, y1 = int(u.max()) + 4, int(v.max()) + 9
    crop = full[y0:y1, x0:x1]
    K_crop = K.copy()
    K_crop[0, 2] -= x0
    K_crop[1, 2] -= y0
    from_full = TsdfVolume(voxel_m=0.003, with_color=False)
    from_crop = TsdfVolume(voxel_m=0.003, with_color=False)
    from_full.integrate(full, K, T_world_camera)
    from_crop.integrate(crop, K_crop, T_world_camera)
    points_full, points_crop = from_full.surface_points(), from_crop.surface_points()
    assert len(points_full) > 300
    assert len(points_crop) == len(points_full)
    assert _nearest_distances(points_crop, points_full).max() < 1e-5
    assert np.abs(np.linalg.norm(points_crop - SPHERE_CENTRE, axis=1) - SPHERE_RADIUS).max() < 3e-3


def test_a_surface_exactly_through_voxel_centres_is_found():
    # Voxels sit at multiples of the voxel size: this plane's nearest voxels hold tsdf 0 exactly
    # (Open3D's own point extraction, which tests t0 * t1 < 0, found no point here).
    T_world_camera = look_at(np.zeros(3), np.array([0.0, 1.0, 0.0]))
    depth = _plane_depth(K, T_world_camera, [0.0, 0.7, 0.0], np.array([0.0, -1.0, 0.0]))
    volume = TsdfVolume(voxel_m=0.01, with_color=False)
    volume.integrate(depth, K, T_world_camera)
    points = volume.surface_points()
    assert len(points) > 1000
    assert np.abs(points[:, 1] - 0.7).max() <= 0.01
    assert len(volume.mesh()[0]) > 1000


def test_a_crop_of_a_dense_frame_matches_too():
    # More valid pixels than SPARSE_PIXELS: the frame's blocks come from Open3D's own lookup.
    T_world_camera = look_at(np.array([0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    normal = np.array([0.0, -1.0, 0.0])
    full = _plane_depth(K, T_world_camera, [0.0, 0.7, 0.0], normal)
    x0, y0 = 101, 57
    crop = full[y0 : y0 + 300, x0 : x0 + 400]
    assert (crop > 0).sum() > tsdf_volume.SPARSE_PIXELS
    K_crop = K.copy()
    K_crop[:2, 2] -= (x0, y0)
    from_crop = TsdfVolume(voxel_m=0.01, with_color=False)
    from_crop.integrate(crop, K_crop, T_world_camera)
    masked = np.zeros_like(full)
    masked[y0 : y0 + 300, x0 : x0 + 400] = crop
    from_full = TsdfVolume(voxel_m=0.01, with_color=False)
    from_full.integrate(masked, K, T_world_camera)
    points_crop = from_crop.surface_points()
    assert len(points_crop) > 1000
    assert np.abs(points_crop[:, 1] - 0.7).max() <= 0.01
    assert _nearest_distances(points_crop, from_full.surface_points()).max() < 1e-5


# -- (d) the depth range -------------------------------------------------------------------------


def test_depth_outside_the_range_is_ignored():
    T_world_camera = look_at(np.zeros(3), np.array([0.0, 1.0, 0.0]))
    normal = np.array([0.0, -1.0, 0.0])
    near = _plane_depth(K, T_world_camera, [0.0, 0.3, 0.0], normal)
    far = _plane_depth(K, T_world_camera, [0.0, 1.5, 0.0], normal)
    inside = _plane_depth(K, T_world_camera, [0.0, 0.8, 0.0], normal)
    volume = TsdfVolume(voxel_m=0.01, with_color=False, depth_range_m=(0.4, 1.3))
    for depth in (near, far):
        volume.integrate(depth, K, T_world_camera)
    assert volume.is_empty and volume.block_count() == 0
    # Left third too near, middle third inside, right third too far or not finite.
    mixed = inside.copy()
    mixed[:, : WIDTH // 3] = near[:, : WIDTH // 3]
    mixed[:, 2 * WIDTH // 3 :] = far[:, 2 * WIDTH // 3 :]
    mixed[:10, 2 * WIDTH // 3 :] = np.nan
    volume.integrate(mixed, K, T_world_camera)
    points = volume.surface_points()
    assert len(points) > 500
    assert np.abs(points[:, 1] - 0.8).max() <= 0.01


def test_an_all_zero_depth_is_a_no_op():
    volume = TsdfVolume(voxel_m=0.003, with_color=True)
    volume.integrate(
        np.zeros((HEIGHT, WIDTH), np.float32), K, np.eye(4), np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    )
    assert volume.is_empty
    assert volume.surface_points().shape == (0, 3)
    vertices, faces, colors = volume.mesh()
    assert vertices.shape == (0, 3) and faces.shape == (0, 3) and colors.shape == (0, 3)


def test_blocks_without_a_surface_seen_often_enough_give_an_empty_mesh():
    # One frame: every voxel has weight 1, so at min_weight 5 no voxel counts (Open3D's own
    # extraction raises on a geometry-only grid with blocks and nothing to extract).
    volume = TsdfVolume(voxel_m=0.003, with_color=False)
    T_world_camera = _ring_of_cameras(1)[0]
    volume.integrate(_sphere_depth(K, T_world_camera), K, T_world_camera)
    assert not volume.is_empty and len(volume.mesh()[1]) > 0
    vertices, faces, colors = volume.mesh(min_weight=5.0)
    assert vertices.shape == (0, 3) and faces.shape == (0, 3) and colors is None
    assert volume.surface_points(min_weight=5.0).shape == (0, 3)


def test_valid_pixels_that_miss_open3ds_every_fourth_pixel_still_integrate():
    # Open3D's block lookup samples rows 0, 4, 8...: here only rows 1, 5, 9... hold depth.
    T_world_camera = look_at(np.zeros(3), np.array([0.0, 1.0, 0.0]))
    depth = _plane_depth(K, T_world_camera, [0.0, 0.8, 0.0], np.array([0.0, -1.0, 0.0]))
    depth[np.arange(HEIGHT) % 4 != 1] = 0.0
    assert (depth > 0).sum() > tsdf_volume.SPARSE_PIXELS
    volume = TsdfVolume(voxel_m=0.01, with_color=False)
    volume.integrate(depth, K, T_world_camera)
    assert len(volume.surface_points()) > 100


# -- capacity ----------------------------------------------------------------------------------


def test_the_grid_grows_past_its_initial_capacity_without_losing_blocks():
    small = TsdfVolume(voxel_m=0.01, with_color=False, initial_blocks=1)
    large = TsdfVolume(voxel_m=0.01, with_color=False, initial_blocks=20000)
    normal = np.array([0.0, -1.0, 0.0])
    for step in range(6):
        # A camera sliding 30 cm per frame along a wall: every frame adds new blocks.
        T_world_camera = look_at(np.array([0.3 * step, 0.0, 0.0]), np.array([0.3 * step, 1.0, 0]))
        depth = _plane_depth(K, T_world_camera, [0.0, 0.8, 0.0], normal)
        small.integrate(depth, K, T_world_camera)
        large.integrate(depth, K, T_world_camera)
    assert small.block_count() == large.block_count() > 100
    assert small.memory_bytes() >= small.block_count() * small.bytes_per_block()
    a, b = small.to_arrays(), large.to_arrays()
    for name in ("block_keys", "tsdf", "weight"):
        np.testing.assert_array_equal(a[name], b[name])


# -- (e) checkpoints ---------------------------------------------------------------------------


def test_checkpoint_round_trip_restores_the_volume_exactly(sphere, tmp_path):
    volume, _ = sphere
    np.savez(tmp_path / "volume.npz", **volume.to_arrays())
    with np.load(tmp_path / "volume.npz") as saved:
        restored = TsdfVolume.from_arrays(dict(saved))
    assert restored.block_count() == volume.block_count()
    assert restored.memory_bytes() == volume.memory_bytes()
    assert restored.voxel_m == volume.voxel_m and not restored.with_color
    np.testing.assert_array_equal(restored.surface_points(), volume.surface_points())
    for mine, theirs in zip(restored.mesh()[:2], volume.mesh()[:2], strict=True):
        np.testing.assert_array_equal(mine, theirs)


def test_a_restored_volume_goes_on_integrating_like_the_original():
    original = TsdfVolume(voxel_m=0.01, with_color=True)
    T_world_camera = look_at(np.zeros(3), np.array([0.0, 1.0, 0.0]))
    depth = _plane_depth(K, T_world_camera, [0.0, 0.8, 0.0], np.array([0.0, -1.0, 0.0]))
    color = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
    original.integrate(depth, K, T_world_camera, color)
    restored = TsdfVolume.from_arrays(original.to_arrays())
    T_moved = look_at(np.array([0.2, 0.0, 0.0]), np.array([0.2, 1.0, 0.0]))
    depth = _plane_depth(K, T_moved, [0.0, 0.75, 0.0], np.array([0.0, -1.0, 0.0]))
    for volume in (original, restored):
        volume.integrate(depth, K, T_moved, color)
    for mine, theirs in zip(restored.mesh(), original.mesh(), strict=True):
        np.testing.assert_array_equal(mine, theirs)


# -- (f) bad input -----------------------------------------------------------------------------


def _integrate_args(**changes):
    args = {
        "depth_m": np.full((4, 6), 0.8, np.float32),
        "K": K,
        "T_world_camera": np.eye(4),
        "color": np.zeros((4, 6, 3), np.uint8),
    }
    args.update(changes)
    return args


def _skewed(K):
    K = K.copy()
    K[0, 1] = 0.5
    return K


def _rotation_scaled():
    T = np.eye(4)
    T[:3, :3] *= 1.1
    return T


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        ({"depth_m": np.full((4, 6, 1), 0.8, np.float32)}, "BAD_DEPTH"),
        ({"depth_m": np.full((4, 6), 800, np.uint16)}, "BAD_DEPTH"),
        ({"color": np.zeros((4, 5, 3), np.uint8)}, "SIZE_MISMATCH"),
        ({"color": np.zeros((4, 6), np.uint8)}, "SIZE_MISMATCH"),
        ({"color": np.zeros((4, 6, 3), np.float32)}, "BAD_COLOR"),
        ({"color": None}, "COLOR_REQUIRED"),
        ({"T_world_camera": np.full((4, 4), np.nan)}, "BAD_POSE"),
        ({"T_world_camera": np.eye(3)}, "BAD_POSE"),
        ({"T_world_camera": _rotation_scaled()}, "BAD_POSE"),
        ({"K": np.eye(4)}, "BAD_INTRINSICS"),
        ({"K": K * np.array([[-1.0], [1.0], [1.0]])}, "BAD_INTRINSICS"),
        ({"K": _skewed(K)}, "BAD_INTRINSICS"),
    ],
)
def test_bad_integrate_input_raises_a_typed_error(changes, reason):
    volume = TsdfVolume(voxel_m=0.01, with_color=True)
    with pytest.raises(InvalidArgumentError) as error:
        volume.integrate(**_integrate_args(**changes))
    assert error.value.reason == reason
    assert volume.is_empty


@pytest.mark.parametrize(
    ("settings", "reason"),
    [
        ({"voxel_m": 0.0}, "BAD_VOXEL_SIZE"),
        ({"voxel_m": float("nan")}, "BAD_VOXEL_SIZE"),
        ({"truncation_voxels": 0.5}, "BAD_TRUNCATION"),
        ({"block_resolution": 1}, "BAD_BLOCK_RESOLUTION"),
        ({"depth_range_m": (1.3, 0.4)}, "BAD_DEPTH_RANGE"),
    ],
)
def test_bad_settings_raise_a_typed_error(settings, reason):
    with pytest.raises(InvalidArgumentError) as error:
        TsdfVolume(**{"voxel_m": 0.01, "with_color": False, **settings})
    assert error.value.reason == reason


def test_an_unusable_device_or_weight_raises_a_typed_error(sphere):
    with pytest.raises(InvalidArgumentError) as error:
        TsdfVolume(voxel_m=0.01, with_color=False, device="TPU:0")
    assert error.value.reason == "DEVICE_UNAVAILABLE"
    volume, _ = sphere
    for extract in (volume.surface_points, volume.mesh):
        with pytest.raises(InvalidArgumentError) as error:
            extract(min_weight=0)
        assert error.value.reason == "BAD_MIN_WEIGHT"


def test_a_broken_checkpoint_raises_a_typed_error(sphere):
    volume, _ = sphere
    arrays = volume.to_arrays()
    with pytest.raises(InvalidArgumentError) as error:
        TsdfVolume.from_arrays({k: v for k, v in arrays.items() if k != "tsdf"})
    assert error.value.reason == "BAD_CHECKPOINT"
    with pytest.raises(InvalidArgumentError) as error:
        TsdfVolume.from_arrays({**arrays, "weight": arrays["weight"][:-1]})
    assert error.value.reason == "SIZE_MISMATCH"
