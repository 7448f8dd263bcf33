"""Initial pose and latent from the submap's points, for fruits that hang tilted.

The points are first averaged per 3 mm voxel, the density of a fruit submap (a client may send
raw back-projected depth). Then, following the reference implementation (design brief Sec. 3):
keep the largest DBSCAN cluster (eps 1 cm) of the points; put the centre at the box centre
pushed away from the cameras by half the depth extent the cameras could not see; take the scale
from the box size against the prior's mean shape; start from the prior's mean latent. The
rotation is the hanging pose (object +z = world up) or, where cheap, the best of a few tilted
hypotheses after a short points-only fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fruitmap.completer.decoder_work import record_forward
from fruitmap.errors import FittingError
from fruitmap.geometry import sim3, so3
from fruitmap.geometry.voxel_average import voxel_downsample
from fruitmap.map_resolution import FRUIT_VOXEL_M

WORLD_UP = np.array([0.0, 0.0, 1.0])
# A whole fruit's 3 mm submap holds a few thousand points (largest benchmark pepper: 6234).
# More than this after the voxel average means the points span far more than a fruit (leaves,
# background); a random subset of this size still holds the fruit's cluster.
MAX_CLEANUP_POINTS = 20_000


def at_submap_density(
    points: np.ndarray,
    rng: np.random.Generator,
    voxel_m: float = FRUIT_VOXEL_M,
    max_points: int = MAX_CLEANUP_POINTS,
) -> np.ndarray:
    """The points averaged per 3 mm voxel (the fruit submap's density), at most `max_points`.

    The clean-up below links every pair of points within 1 cm, so its memory grows with density
    times count: 100k raw points on a 4 cm sphere took 26 s and 5.3 GB, 300k were killed for
    memory on a 24 GB machine (docs/api.md, "Limits"). Points that already are a 3 mm
    submap's (the mapper's, the benchmark's) come back unchanged.
    """
    points = voxel_downsample(points, voxel_m)
    if len(points) > max_points:
        points = points[np.sort(rng.choice(len(points), max_points, replace=False))]
    return points


def largest_cluster(points: np.ndarray, eps_m: float = 0.01, min_points: int = 5) -> np.ndarray:
    """Indices of the largest DBSCAN cluster (core points with >= min_points within eps_m,
    linked when closer than eps_m, plus the border points next to them)."""
    tree = cKDTree(points)
    pairs = tree.query_pairs(eps_m, output_type="ndarray")
    n = len(points)
    neighbours = np.bincount(pairs.ravel(), minlength=n) + 1
    core = neighbours >= min_points
    if not core.any():
        raise FittingError(
            f"no cluster of {min_points} points within {eps_m * 100:.0f} cm among the "
            f"{n} submap points",
            reason="NO_CLUSTER",
        )
    core_pairs = pairs[core[pairs[:, 0]] & core[pairs[:, 1]]]
    graph = scipy.sparse.coo_matrix(
        (np.ones(len(core_pairs)), (core_pairs[:, 0], core_pairs[:, 1])), shape=(n, n)
    )
    _, labels = connected_components(graph, directed=False)
    labels = np.where(core, labels, -1)
    # Border points join the cluster of a core neighbour.
    mixed = pairs[core[pairs[:, 0]] != core[pairs[:, 1]]]
    core_end = np.where(core[mixed[:, 0]], mixed[:, 0], mixed[:, 1])
    border_end = np.where(core[mixed[:, 0]], mixed[:, 1], mixed[:, 0])
    labels[border_end] = labels[core_end]
    counts = np.bincount(labels[labels >= 0])
    return np.nonzero(labels == np.argmax(counts))[0]


@dataclass(frozen=True)
class ShapeExtent:
    """Bounding box of the prior's mean shape in the object frame (metres)."""

    width_m: float  # max of the x and y extents
    height_m: float  # z extent
    centre: np.ndarray
    radius_m: float  # largest distance of the shape from the object origin
    inside_points: np.ndarray  # (<= 64, 3) grid points inside the mean shape


_EXTENT_CACHE: dict[int, tuple[object, ShapeExtent]] = {}


def _mean_extent(prior) -> ShapeExtent:
    from fruitmap.priors.meshing import sdf_grid

    axis, values = sdf_grid(prior, prior.latent_mean, prior.radius_bound_m / 24.0)
    record_forward(values.size)  # decoded outside fruitmap.completer.decoding, counted here
    inside = np.argwhere(values < 0.0)
    if len(inside) == 0:
        raise FittingError("the prior's mean shape is empty", reason="EMPTY_SHAPE")
    low, high = axis[inside.min(axis=0)], axis[inside.max(axis=0)]
    step = axis[1] - axis[0]
    size = high - low + step
    radius = float(np.linalg.norm(axis[inside], axis=1).max()) + np.sqrt(3.0) * step
    probes = axis[inside[:: max(1, len(inside) // 64)]]
    return ShapeExtent(
        float(max(size[0], size[1])), float(size[2]), 0.5 * (low + high), radius, probes
    )


def mean_shape_extent(prior) -> ShapeExtent:
    """The mean shape's box (cached per prior object; a server holds a few priors)."""
    cached = _EXTENT_CACHE.get(id(prior))
    if cached is None or cached[0] is not prior:
        cached = (prior, _mean_extent(prior))
        _EXTENT_CACHE[id(prior)] = cached
    return cached[1]


@dataclass
class InitialGuess:
    T_world_object: np.ndarray
    latent: np.ndarray
    points_world: np.ndarray  # cleaned cluster
    view_direction: np.ndarray | None  # horizontal, from the cameras towards the fruit


def initial_guess(
    points_world: np.ndarray,
    camera_centres: np.ndarray,
    prior,
    *,
    cluster_eps_m: float = 0.01,
    scale_range: tuple[float, float] = (0.5, 1.25),
) -> InitialGuess:
    """Cluster clean-up, box centre pushed away from the cameras, scale from the box size."""
    keep = largest_cluster(points_world, cluster_eps_m)
    points = points_world[keep]
    if len(points) < 10:
        raise FittingError(
            f"only {len(points)} points survive the cluster clean-up", reason="TOO_FEW_POINTS"
        )
    centroid = points.mean(axis=0)
    view = None
    if len(camera_centres):
        towards = centroid - np.mean(camera_centres, axis=0)
        towards[2] = 0.0
        if np.linalg.norm(towards) > 1e-6:
            view = towards / np.linalg.norm(towards)
    depth_axis = view if view is not None else np.array([1.0, 0.0, 0.0])
    side_axis = np.cross(WORLD_UP, depth_axis)
    axes = np.stack([depth_axis, side_axis, WORLD_UP])
    coordinates = points @ axes.T
    low, high = coordinates.min(axis=0), coordinates.max(axis=0)
    extent = high - low
    centre = axes.T @ (0.5 * (low + high))
    if view is not None:
        # The cameras see the near side only: the full depth extent is about the side extent.
        centre += view * 0.5 * max(extent[1] - extent[0], 0.0)
    mean = mean_shape_extent(prior)
    scale = max(extent[1] / mean.width_m, extent[2] / mean.height_m)
    scale = float(np.clip(scale, *scale_range))
    # The object origin is the box centre of the shape; the mean shape's box may be offset.
    return InitialGuess(
        pose_at(centre, scale, np.eye(3), mean), prior.latent_mean.copy(), points, view
    )


def pose_at(centre: np.ndarray, scale: float, R: np.ndarray, mean: ShapeExtent) -> np.ndarray:
    """T_world_object placing the mean shape's box centre at `centre` (world)."""
    return sim3.from_parts(scale, R, centre - scale * (R @ mean.centre))


def tilt_hypotheses(
    view: np.ndarray | None, count: int, tilt_deg: float = 30.0
) -> list[np.ndarray]:
    """Rotations R_world_object: upright first, then +z tilted by `tilt_deg` towards, away from
    and to both sides of the cameras (count - 1 of them, evenly spread in azimuth)."""
    rotations = [np.eye(3)]
    if count <= 1:
        return rotations
    base = view if view is not None else np.array([1.0, 0.0, 0.0])
    side = np.cross(WORLD_UP, base)
    for k in range(count - 1):
        azimuth = 2.0 * np.pi * k / (count - 1)
        direction = np.cos(azimuth) * base + np.sin(azimuth) * side
        # Tilting +z towards `direction` is a rotation about up x direction.
        rotations.append(so3.exp(np.radians(tilt_deg) * np.cross(WORLD_UP, direction)))
    return rotations
