"""A fixed, seeded set of partially seen fruits: the completer's benchmark cases.

Each case is one fruit as the completer meets it after mapping:
- the true shape is `generate_fruit(species, seed)` with a seed from SCENE_SEEDS (never a
  training shape), or a shape the caller gives (e.g. a real scan imported into the object frame
  by `fruitmap scans import`), at a random pose tilted 0-45 degrees from upright with any yaw,
  scale 1;
- 0-6 leaves (flat ellipses 1-3 fruit radii in front of it) and a background plane (the next
  row) behind it; leaves and camera arc are re-drawn until the visibility is near a per-case
  target spread over 30-90 %;
- 5 views from a robot-like horizontal arc (40-160 degrees wide) 0.4-0.7 m away (0.25-0.45 m
  for strawberry), a 640 x 480 pinhole camera aimed near the fruit, depth by ray casting
  (Open3D RaycastingScene) with the synthetic sequences' D435 noise model
  (fruitmap.synth.sensor: quadratic axial noise, grazing, edge, stereo-shadow and speckle
  dropouts; near limit 0.2 m), mm quantisation by the wire format, and segmenter-like masks
  (each view's mask eroded or dilated by one pixel at random, so dilated masks pick up leaf and
  background depth); pixel convention of fruitmap.geometry.camera (integer pixel = centre);
- "mapper-like" points: the masked pixels of all views back-projected with their noisy depth
  and averaged per 3 mm voxel, as a 3 mm fruit TSDF would return them.

`visibility` is the fraction of 4000 surface samples that at least one view sees unoccluded;
`unoccluded` is, per view, the share of the samples the view would see without leaves that it
sees with them (how much of the fruit's visible side the leaves leave in view), averaged over
the views. A set can target either measure (`make_case(..., target="unoccluded")`): one view
sees at most about half the surface, so single-view sets spread the unoccluded share instead.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import trimesh

from fruitmap.completer.types import CompletionInput
from fruitmap.geometry.camera import look_at, pixel_directions
from fruitmap.geometry.voxel_average import fused_points
from fruitmap.species import SCENE_SEEDS
from fruitmap.synth.sensor import D435, apply_depth_noise

IMAGE_WIDTH, IMAGE_HEIGHT, FOCAL_PX = 640, 480, 610.0
VIEWS = 5
# Offset into SCENE_SEEDS, so these fruits differ from the synthetic rows' fruits.
SEED_OFFSET = 50_000
CAMERA_DISTANCE_M = {"sweet_pepper": (0.40, 0.70), "strawberry": (0.25, 0.45)}
# Any other species (e.g. apples, whose size is near the pepper's).
DEFAULT_CAMERA_DISTANCE_M = CAMERA_DISTANCE_M["sweet_pepper"]
VISIBILITY_RANGE = (0.30, 0.90)
# The hard set (`case_set="hard"`): 3-6 large leaves in front, five views from a 20 cm stretch
# of travel along the row (a robot passing, not circling), 5-60 % of the surface seen, and its
# own fruits (another seed offset).
CASE_SETS = ("standard", "hard")
HARD_SEED_OFFSET = 70_000
HARD_VISIBILITY_RANGE = (0.05, 0.60)
HARD_TRAVEL_M = 0.20
_FRUIT = 0  # geometry id of the fruit in the ray-casting scene
# Largest extent of a given shape: a fruit these cameras (0.25-0.7 m away, 640 x 480,
# f = 610 px) see as more than a few pixels and less than the whole image.
GIVEN_SHAPE_EXTENT_RANGE_M = (0.01, 0.3)
# The synthetic sequences' D435 model, with its near limit at 0.2 m: the brief's strawberry
# camera comes as close as 0.25 m (a D405-like close-range camera).
SENSOR = dataclasses.replace(D435, min_depth_m=0.2)


@dataclass
class PartialFruitCase:
    name: str
    species: str
    seed: int
    T_world_object: np.ndarray  # true pose (scale 1)
    mesh_world: trimesh.Trimesh  # true complete shape, world frame
    inp: CompletionInput
    visibility: float
    shape_source: str = "procedural"  # "procedural" or the file a given shape came from
    unoccluded: float = 0.0  # mean over the views of the visible side's unoccluded share


def _random_rotation(rng: np.random.Generator, max_tilt_deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    yaw = rng.uniform(0.0, 2.0 * np.pi)
    tilt = np.radians(rng.uniform(0.0, max_tilt_deg))
    axis_angle = rng.uniform(0.0, 2.0 * np.pi)
    axis = np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0])
    return (Rotation.from_rotvec(tilt * axis) * Rotation.from_rotvec([0.0, 0.0, yaw])).as_matrix()


def _ellipse(centre, normal, a: float, b: float, segments: int = 24):
    normal = normal / np.linalg.norm(normal)
    u = np.cross(normal, [0.0, 0.0, 1.0])
    u = u / np.linalg.norm(u) if np.linalg.norm(u) > 1e-6 else np.array([1.0, 0.0, 0.0])
    v = np.cross(normal, u)
    angles = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    rim = centre + a * np.cos(angles)[:, None] * u + b * np.sin(angles)[:, None] * v
    vertices = np.vstack([centre, rim])
    faces = np.array([[0, 1 + i, 1 + (i + 1) % segments] for i in range(segments)])
    return vertices, faces


@dataclass(frozen=True)
class LeafLayout:
    """Where a set's leaves go and how big they are, in fruit radii: `distance` in front of the
    fruit, within +-`spread` sideways and up, `size` across (semi-axis), `aspect` its width."""

    distance: tuple[float, float]
    spread: float
    normal_noise: float
    size: tuple[float, float]
    aspect: tuple[float, float]


STANDARD_LEAVES = LeafLayout((1.0, 3.0), 1.6, 0.5, (0.6, 1.4), (0.4, 0.7))
# The hard set's: larger, nearer and more in front of the fruit.
LARGE_LEAVES = LeafLayout((1.0, 2.5), 1.2, 0.4, (1.0, 2.0), (0.5, 0.8))


def _leaves(rng, centre, towards_camera, radius_m, count, layout: LeafLayout = STANDARD_LEAVES):
    meshes = []
    side = np.cross(towards_camera, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    for _ in range(count):
        position = (
            centre
            + rng.uniform(*layout.distance) * radius_m * towards_camera
            + rng.uniform(-layout.spread, layout.spread) * radius_m * side
            + rng.uniform(-layout.spread, layout.spread) * radius_m * np.array([0.0, 0.0, 1.0])
        )
        normal = towards_camera + rng.normal(0.0, layout.normal_noise, 3)
        a = rng.uniform(*layout.size) * radius_m
        meshes.append(_ellipse(position, normal, a, a * rng.uniform(*layout.aspect)))
    return meshes


def _camera_travel(rng, species: str, centre: np.ndarray, views: int = VIEWS):
    """The hard set's cameras: `views` eyes on a straight 20 cm stretch of the aisle (y < 0),
    passing the fruit at a random offset along the row."""
    distance_m = rng.uniform(*CAMERA_DISTANCE_M.get(species, DEFAULT_CAMERA_DISTANCE_M))
    along = rng.uniform(-0.15, 0.15) + np.linspace(-HARD_TRAVEL_M / 2, HARD_TRAVEL_M / 2, views)
    height = rng.uniform(-0.1, 0.15) * distance_m
    eyes = [centre + np.array([x, -distance_m, height]) for x in along]
    towards_camera = np.mean(eyes, axis=0) - centre
    return eyes, towards_camera / np.linalg.norm(towards_camera)


def _scene(fruit: trimesh.Trimesh, leaves, background):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    parts = [(fruit.vertices, fruit.faces), *leaves] + ([] if background is None else [background])
    for vertices, faces in parts:
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(vertices, np.float32)),
            o3d.core.Tensor(np.asarray(faces, np.uint32)),
        )
    return scene


def _cast(scene, origins: np.ndarray, directions: np.ndarray):
    import open3d as o3d

    rays = np.hstack([origins, directions]).astype(np.float32)
    hits = scene.cast_rays(o3d.core.Tensor(rays))
    t = hits["t_hit"].numpy()
    geometry = hits["geometry_ids"].numpy().astype(np.int64)
    # Geometry ids: 0 fruit, 1..L leaves, L+1 background.
    return t, geometry


def _seen_from(scene, samples: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Which surface samples the eye sees (the first hit along its ray is the sample)."""
    directions = samples - eye
    distance = np.linalg.norm(directions, axis=1)
    t, geometry = _cast(scene, np.broadcast_to(eye, samples.shape), directions / distance[:, None])
    return (geometry == _FRUIT) & (np.abs(t - distance) < 1.5e-3)


def _visibility(scene, samples: np.ndarray, eyes: list[np.ndarray]) -> float:
    seen = np.zeros(len(samples), dtype=bool)
    for eye in eyes:
        seen |= _seen_from(scene, samples, eye)
    return float(seen.mean())


def _unoccluded(scene, fruit_only, samples: np.ndarray, eyes: list[np.ndarray]) -> float:
    shares = []
    for eye in eyes:
        own_side = _seen_from(fruit_only, samples, eye)
        seen = _seen_from(scene, samples, eye) & own_side
        shares.append(seen.sum() / max(int(own_side.sum()), 1))
    return float(np.mean(shares))


def _render(scene, T_world_camera: np.ndarray, K: np.ndarray):
    """(depth_m (H,W) float32, label (H,W): 0 none, 1 fruit, 2 other, cos of incidence)."""
    import open3d as o3d

    u, v = np.meshgrid(np.arange(IMAGE_WIDTH), np.arange(IMAGE_HEIGHT))
    # Unnormalised directions with unit z in the camera: t_hit is then the depth along the axis.
    directions = pixel_directions(K, u, v).reshape(-1, 3) @ T_world_camera[:3, :3].T
    origins = np.broadcast_to(T_world_camera[:3, 3], directions.shape)
    rays = np.hstack([origins, directions]).astype(np.float32)
    hits = scene.cast_rays(o3d.core.Tensor(rays))
    t = hits["t_hit"].numpy()
    geometry = hits["geometry_ids"].numpy().astype(np.int64)
    normals = hits["primitive_normals"].numpy()
    hit = np.isfinite(t)
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    cos_incidence = np.abs(np.sum(normals * unit, axis=1))
    depth = np.where(hit, t, 0.0).astype(np.float32).reshape(IMAGE_HEIGHT, IMAGE_WIDTH)
    label = np.where(geometry == _FRUIT, 1, np.where(hit, 2, 0))
    shape = (IMAGE_HEIGHT, IMAGE_WIDTH)
    return depth, label.reshape(shape), cos_incidence.reshape(shape)


def _segmenter_mask(rng, fruit: np.ndarray) -> np.ndarray:
    import cv2

    kernel = np.ones((3, 3), np.uint8)
    choice = rng.integers(3)
    image = fruit.astype(np.uint8)
    if choice == 1:
        image = cv2.erode(image, kernel)
    elif choice == 2:
        image = cv2.dilate(image, kernel)
    return image.astype(bool)


def _camera_arc(rng, species: str, centre: np.ndarray, views: int = VIEWS):
    """A robot in the aisle (y < 0) passing the fruit: `views` eyes on a horizontal arc (one
    view: the arc's middle)."""
    distance_m = rng.uniform(*CAMERA_DISTANCE_M.get(species, DEFAULT_CAMERA_DISTANCE_M))
    span = np.radians(rng.uniform(40.0, 160.0)) if views > 1 else 0.0
    azimuths = -np.pi / 2 + rng.uniform(-0.3, 0.3) + np.linspace(-span / 2, span / 2, views)
    height = rng.uniform(-0.1, 0.15)
    eyes = [
        centre + distance_m * np.array([np.cos(a), np.sin(a), height]) / np.hypot(1.0, height)
        for a in azimuths
    ]
    towards_camera = np.mean(eyes, axis=0) - centre
    return eyes, towards_camera / np.linalg.norm(towards_camera)


def _observed_views(scene, eyes, centre, radius_m, K, rng) -> list:
    """The cropped, noisy views of the fruit from `eyes` (views where its mask has fewer than
    50 pixels are left out, as a mapper would not list them)."""
    from fruitmap.view_crops import crop_view

    observed = []
    for eye in eyes:
        aim = centre + rng.normal(0.0, 0.3 * radius_m, 3)
        T_world_camera = look_at(eye, aim)
        depth, label, cos_incidence = _render(scene, T_world_camera, K)
        mask = _segmenter_mask(rng, label == 1)
        if mask.sum() < 50:
            continue  # hidden behind a leaf in this view: a mapper would not list it
        noisy = apply_depth_noise(depth, rng, cos_incidence, SENSOR)
        observed.append(crop_view(K, T_world_camera, noisy, mask))
    return observed


def make_case(
    species: str,
    index: int,
    count: int,
    first: int = 0,
    shape: trimesh.Trimesh | None = None,
    shape_source: str = "procedural",
    *,
    views: int = VIEWS,
    target: str = "visibility",
    case_set: str = "standard",
) -> PartialFruitCase:
    """Case `index` of a set of `count` starting at case number `first`: its visibility target
    is spread over 30-90 % within the set, its seed is the case number's. `shape` (object frame,
    metres) replaces the procedural true shape; pose, leaves and views are drawn the same way.
    `views` cameras on the arc; `target` is the measure spread over 30-90 %: "visibility" or
    "unoccluded" (see the module docstring). `case_set` "hard": large leaves, a short stretch
    of travel, 5-60 % seen (HARD_* above)."""
    from fruitmap.completer.request_codec import MIN_POINTS
    from fruitmap.evaluation.metrics import sample_surface
    from fruitmap.shapes.procedural import generate_fruit

    if case_set not in CASE_SETS:
        raise ValueError(f"case_set must be one of {CASE_SETS}, got {case_set!r}")
    hard = case_set == "hard"
    seed = SCENE_SEEDS.start + (HARD_SEED_OFFSET if hard else SEED_OFFSET) + first + index
    rng = np.random.default_rng(seed)
    fruit_object = generate_fruit(species, seed) if shape is None else shape.copy()
    radius_m = float(np.linalg.norm(fruit_object.vertices, axis=1).max())
    T_world_object = np.eye(4)
    T_world_object[:3, :3] = _random_rotation(rng, 45.0)
    T_world_object[:3, 3] = [rng.uniform(-0.2, 0.2), 0.0, rng.uniform(0.8, 1.6)]
    fruit = fruit_object.copy()
    fruit.apply_transform(T_world_object)
    centre = T_world_object[:3, 3]

    samples = sample_surface(fruit, 4000, rng)
    if target not in ("visibility", "unoccluded"):
        raise ValueError(f"target must be 'visibility' or 'unoccluded', got {target!r}")
    low, high = HARD_VISIBILITY_RANGE if hard else VISIBILITY_RANGE
    goal = low + (high - low) * ((index + 0.5) / count)
    fruit_only = _scene(fruit, [], None)
    K = np.array([[FOCAL_PX, 0.0, IMAGE_WIDTH / 2], [0.0, FOCAL_PX, IMAGE_HEIGHT / 2], [0, 0, 1.0]])

    def shown(attempt):
        """(scene, eyes, views, fused points) of an arrangement whose views give a request's
        worth of points (a completer refuses fewer than MIN_POINTS), else None."""
        eyes, background, leaves, _ = attempt
        scene = _scene(fruit, leaves, background)
        observed = _observed_views(scene, eyes, centre, radius_m, K, rng)
        points = fused_points(observed) if observed else None
        if points is not None and len(points) >= MIN_POINTS:
            return scene, eyes, observed, points
        return None

    attempts, chosen = [], None
    for _attempt in range(60):
        if hard:
            eyes, towards_camera = _camera_travel(rng, species, centre, views)
            background = _ellipse(centre - 0.5 * towards_camera, towards_camera, 2.0, 2.0, 8)
            count = int(rng.integers(2, 7))
            leaves = _leaves(rng, centre, towards_camera, radius_m, count, LARGE_LEAVES)
        else:
            eyes, towards_camera = _camera_arc(rng, species, centre, views)
            background = _ellipse(centre - 0.5 * towards_camera, towards_camera, 2.0, 2.0, 8)
            leaves = _leaves(rng, centre, towards_camera, radius_m, int(rng.integers(0, 7)))
        scene = _scene(fruit, leaves, background)
        if target == "visibility":
            measure = _visibility(scene, samples, eyes)
        else:
            measure = _unoccluded(scene, fruit_only, samples, eyes)
        attempts.append((eyes, background, leaves, measure))
        if abs(measure - goal) < 0.04:
            chosen = shown(attempts[-1])
            if chosen is not None:
                break
    if chosen is None:
        # None close enough: the attempt nearest the goal (the first of equals) that shows it.
        attempts.sort(key=lambda attempt: abs(attempt[3] - goal))
        for attempt in attempts:
            chosen = shown(attempt)
            if chosen is not None:
                break
        else:
            raise RuntimeError(
                f"case {index} of {species}: no arrangement shows {MIN_POINTS} points of the fruit"
            )
    scene, eyes, observed, points_world = chosen
    visibility = _visibility(scene, samples, eyes)
    unoccluded = _unoccluded(scene, fruit_only, samples, eyes)
    return PartialFruitCase(
        name=f"{species}-{'hard-' if hard else ''}{first + index:02d}",
        species=species,
        seed=seed,
        T_world_object=T_world_object,
        mesh_world=fruit,
        inp=CompletionInput(species=species, points_world=points_world, views=observed),
        visibility=visibility,
        shape_source=shape_source,
        unoccluded=unoccluded,
    )


def given_shapes(folder, scale: float = 1.0) -> list[tuple[trimesh.Trimesh, str]]:
    """The object-frame meshes of `folder` (fruitmap.synth.fruits.load_fruit_meshes) scaled by
    `scale`, as (mesh, file name) pairs for `partial_fruit_cases(shapes=...)`; a scaled mesh
    outside GIVEN_SHAPE_EXTENT_RANGE_M is InvalidArgumentError (BAD_ARG)."""
    from pathlib import Path

    from fruitmap.errors import InvalidArgumentError
    from fruitmap.synth.fruits import load_fruit_meshes

    low, high = GIVEN_SHAPE_EXTENT_RANGE_M
    shapes = []
    for mesh, path in load_fruit_meshes(folder):
        mesh.apply_scale(scale)
        extent_m = float(np.max(mesh.extents))
        if not low <= extent_m <= high:
            raise InvalidArgumentError(
                f"{path} x --mesh-scale {scale:g} is {1000 * extent_m:.0f} mm across; a case "
                f"needs {1000 * low:.0f}-{1000 * high:.0f} mm (its cameras are 0.25-0.7 m away)",
                reason="BAD_ARG",
            )
        shapes.append((mesh, Path(path).name))
    return shapes


def partial_fruit_cases(
    species: str,
    count: int = 20,
    first: int = 0,
    shapes: list[tuple[trimesh.Trimesh, str]] | None = None,
    case_set: str = "standard",
) -> list[PartialFruitCase]:
    """The benchmark's fixed cases of `species` (the same for the same `count` and `first`).

    `first` > 0 gives another set of fresh shapes with the same visibility spread, e.g. to check
    on cases no setting was chosen on (`fruitmap bench completer --first-case 1000`).
    `shapes` ((mesh, source) pairs, e.g. from fruitmap.synth.fruits.load_fruit_meshes) replaces
    the procedural shapes: case i has shape i mod len(shapes), so with count a multiple of
    len(shapes) every shape is seen at visibilities spread over the whole range."""
    if not shapes:
        return [
            make_case(species, index, count, first, case_set=case_set) for index in range(count)
        ]
    return [
        make_case(species, index, count, first, *shapes[index % len(shapes)], case_set=case_set)
        for index in range(count)
    ]
