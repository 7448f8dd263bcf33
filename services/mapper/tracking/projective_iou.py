"""Projective tracking (Panoptic Multi-TSDFs, Schmid et al. 2022; Pan et al. 2023).

Each active submap's surface is rendered into the new frame; a segmenter mask is matched to a
submap of its class when the rendered and predicted masks overlap (IoU >= 0.15) and the rendered
depth agrees with the measured depth (median within 3 voxels), greedily, best IoU first,
one-to-one. Masks left unmatched are the allocator's business.

One addition to the paper's rule: a pair whose overlap covers >= half of the detection is
admitted too (depth gate still applies), for a fruit now mostly hidden whose submap's silhouette
is larger than what the segmenter sees. On 12 synthetic rows (studies/mapper_tracking_rule.py)
it kept 21 more of 3731 fruit detections in their fruit's submap than IoU alone, with no split,
merge or false fruit more; greedy by IoU still lets a full view win over such a part. The depth
gate stays at the paper's 3 voxels: 4 removed the one split seen (1 cm/m odometry drift put a
submap 9.4 mm off its fruit) and changed nothing on the 10 rows without drift.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from fruitmap.errors import InvalidArgumentError
from fruitmap.mapper.tracking.detections import Detection

# Points nearer than this are culled: the splat kernel grows as 1/z, and the sensor measures
# nothing under 0.3 m anyway.
NEAR_M = 0.05
# A z-buffer pixel farther than its neighbourhood's nearest point by more than this many voxels
# is taken to be the back of the fruit seen through a gap between front points.
BACK_SURFACE_VOXELS = 3.0
# The splat radius in point spacings (see _render).
HOLE_RADIUS_SPACINGS = 0.6
# The second stage joins a detection to a submap only if the two together are at most this
# much larger than the larger of them (decision 002).
MAX_EXTENT_GROWTH = 1.1
# Nothing outside a rendered box: no reflected points at its edges.
BORDER = cv2.BORDER_CONSTANT


@dataclass(frozen=True, eq=False)
class TrackTarget:
    """A submap as the tracker sees it."""

    submap_id: int
    species: str
    surface_world: np.ndarray  # (N, 3) float64 surface points of the submap
    voxel_m: float  # the submap's voxel size (depth tolerance is in voxels)
    # The true fruit, where synthetic data tells (the ground-truth tracker's key); unused here.
    groundtruth_id: int | None = None


@dataclass(frozen=True)
class Match:
    """A detection of this frame assigned to a submap."""

    label: int
    submap_id: int
    iou: float
    depth_error_m: float  # median |rendered - measured depth| over the overlap


@dataclass(frozen=True, eq=False)
class RenderedTarget:
    """A submap's surface rendered into the frame, inside its box only."""

    submap_id: int
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive) in the image
    mask: np.ndarray  # (h, w) bool inside box
    depth_m: np.ndarray  # (h, w) float32, inf where the mask is False


def _bad(message: str, reason: str) -> InvalidArgumentError:
    return InvalidArgumentError(message, reason=reason)


def _checked_intrinsics(K: Any) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all() or not (K[0, 0] > 0 and K[1, 1] > 0):
        raise _bad(
            f"K must be a finite 3x3 matrix with fx, fy > 0, got {K.shape}", "BAD_INTRINSICS"
        )
    return K


def _checked_pose(T: Any, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise _bad(f"{name} must be a finite 4x4 matrix, got {T.shape}", "BAD_POSE")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-5) or np.linalg.det(R) <= 0:
        raise _bad(f"{name} must be a rigid transform", "BAD_POSE")
    return T


def _checked_image_shape(image_shape: Any) -> tuple[int, int]:
    shape = tuple(int(n) for n in image_shape)
    if len(shape) != 2 or min(shape) <= 0:
        raise _bad(f"image_shape must be (H, W) > 0, got {image_shape}", "SIZE_MISMATCH")
    return shape  # type: ignore[return-value]


def _greedy(pairs: list[Match], key) -> list[Match]:
    """One-to-one matches: the pairs in `key` order, each taken unless its label or its submap
    already is."""
    matches, labels, submaps = [], set(), set()
    for match in sorted(pairs, key=key):
        if match.label not in labels and match.submap_id not in submaps:
            matches.append(match)
            labels.add(match.label)
            submaps.add(match.submap_id)
    return matches


def _detection_points(detection, depth, K, T_world_camera, band_m: float) -> np.ndarray:
    """World points of the detection's pixels near its median depth (at most ~400)."""
    x0, y0, x1, y1 = detection.box
    mask = detection.mask[y0:y1, x0:x1]
    measured = depth[y0:y1, x0:x1]
    valid = mask & (measured > 0)
    if not valid.any():
        return np.zeros((0, 3))
    median = float(np.median(measured[valid]))
    valid &= np.abs(measured - median) <= band_m
    v, u = np.nonzero(valid)
    step = max(1, len(u) // 400)
    u, v = u[::step] + x0, v[::step] + y0
    z = depth[v, u].astype(np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(z)], axis=1)
    return (rays * z[:, None]) @ T_world_camera[:3, :3].T + T_world_camera[:3, 3]


def render_target(
    target: TrackTarget, K: np.ndarray, T_camera_world: np.ndarray, image_shape: tuple[int, int]
) -> RenderedTarget | None:
    """The silhouette and depth of the target's surface in an (H, W) image; None if unseen."""
    return _render(
        target,
        _checked_intrinsics(K),
        _checked_pose(T_camera_world, "T_camera_world"),
        _checked_image_shape(image_shape),
    )


def _render(
    target: TrackTarget, K: np.ndarray, T_camera_world: np.ndarray, shape: tuple[int, int]
) -> RenderedTarget | None:
    height, width = shape
    points = np.asarray(target.surface_world, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise _bad(f"surface_world must be (N, 3), got {points.shape}", "SIZE_MISMATCH")
    points_camera = points @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
    z = points_camera[:, 2]
    in_front = z > NEAR_M
    if not in_front.any():
        return None
    points_camera, z = points_camera[in_front], z[in_front]
    u = K[0, 0] * points_camera[:, 0] / z + K[0, 2]
    v = K[1, 1] * points_camera[:, 1] / z + K[1, 2]
    # Integer pixel coordinates are pixel centres: pixel i covers [i - 0.5, i + 0.5).
    in_image = (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
    if not in_image.any():
        return None
    # Neighbouring surface points lie about a voxel apart, f * voxel / z pixels at depth z; the
    # widest hole between three of them takes a disc of ~0.6 of that spacing (a triangle's
    # circumradius), plus the rounding to pixel centres: a closing with a larger disc fills the
    # holes, not the silhouette (which it never grows).
    spacing_px = max(K[0, 0], K[1, 1]) * target.voxel_m / float(z[in_image].min())
    radius = max(1, int(np.ceil(HOLE_RADIUS_SPACINGS * spacing_px + 0.5)))
    # Points just outside the image still splat into it.
    near_image = (
        (u >= -0.5 - radius)
        & (u < width - 0.5 + radius)
        & (v >= -0.5 - radius)
        & (v < height - 0.5 + radius)
    )
    column = np.rint(u[near_image]).astype(np.int64)
    row = np.rint(v[near_image]).astype(np.int64)
    z = z[near_image].astype(np.float32)
    x0, y0 = int(column.min()) - radius, int(row.min()) - radius
    x1, y1 = int(column.max()) + radius + 1, int(row.max()) + radius + 1
    w, h = x1 - x0, y1 - y0

    # Z-buffer: the nearest point per pixel.
    zbuffer = np.full(h * w, np.inf, dtype=np.float32)
    np.minimum.at(zbuffer, (row - y0) * w + (column - x0), z)
    zbuffer = zbuffer.reshape(h, w)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    hit = np.isfinite(zbuffer)
    mask = cv2.morphologyEx(hit.view(np.uint8), cv2.MORPH_CLOSE, kernel).view(bool)
    # Erosion of depth with an inf background is a min filter: the nearest point around. A
    # z-buffer pixel well behind it is the back of the fruit seen through a hole in the front.
    nearest = cv2.erode(zbuffer, kernel)
    front = hit & (zbuffer <= nearest + np.float32(BACK_SURFACE_VOXELS * target.voxel_m))
    # Holes take the mean depth of the front points around (the nearest one would be biased
    # towards the camera on a slope by up to the radius times the slope).
    kernel_f = kernel.astype(np.float32)
    front_f = front.astype(np.float32)
    depth_sum = cv2.filter2D(
        np.where(front, zbuffer, 0.0).astype(np.float32), -1, kernel_f, borderType=BORDER
    )
    count = cv2.filter2D(front_f, -1, kernel_f, borderType=BORDER)
    with np.errstate(divide="ignore", invalid="ignore"):
        filled = depth_sum / count
    depth = np.where(front, zbuffer, filled)
    depth = np.where(mask & np.isfinite(depth), depth, np.float32(np.inf)).astype(np.float32)
    mask = np.isfinite(depth)

    # Only the part inside the image.
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    inside = (slice(cy0 - y0, cy1 - y0), slice(cx0 - x0, cx1 - x0))
    mask, depth = mask[inside], depth[inside]
    if not mask.any():
        return None
    return RenderedTarget(
        submap_id=target.submap_id,
        box=(cx0, cy0, cx1, cy1),
        mask=np.ascontiguousarray(mask),
        depth_m=np.ascontiguousarray(depth, dtype=np.float32),
    )


class ProjectiveIouTracker:
    """Matches detections to submaps by rendered-mask IoU and depth agreement, greedily."""

    def __init__(
        self,
        *,
        min_iou: float = 0.15,
        depth_tolerance_voxels: float = 3.0,
        min_overlap_pixels: int = 20,
        min_containment: float | None = 0.5,
        occlusion_margin_m: float = 0.02,
        max_fruit_height_m: dict[str, float] | None = None,
        proximity_fraction: float = 0.4,
    ):
        """min_containment: also admit a pair whose overlap covers at least this fraction of
        the detection (a fruit mostly hidden since the submap saw it); None: IoU alone.
        occlusion_margin_m: rendered pixels whose measured depth is nearer than this are hidden
        by something in front and left out of the comparison.
        max_fruit_height_m, proximity_fraction: the second stage for what the first left
        unmatched (see _proximity_matches); no species listed: no second stage."""
        if not 0.0 <= min_iou <= 1.0:
            raise _bad(f"min_iou must be in [0, 1], got {min_iou}", "BAD_TRACKER_SETTING")
        if not depth_tolerance_voxels > 0:
            raise _bad("depth_tolerance_voxels must be > 0", "BAD_TRACKER_SETTING")
        if min_overlap_pixels < 1:
            raise _bad("min_overlap_pixels must be >= 1", "BAD_TRACKER_SETTING")
        if min_containment is not None and not 0.0 < min_containment <= 1.0:
            raise _bad("min_containment must be in (0, 1] or None", "BAD_TRACKER_SETTING")
        self.min_iou = float(min_iou)
        self.depth_tolerance_voxels = float(depth_tolerance_voxels)
        self.min_overlap_pixels = int(min_overlap_pixels)
        self.min_containment = None if min_containment is None else float(min_containment)
        self.occlusion_margin_m = float(occlusion_margin_m)
        self.max_fruit_height_m = dict(max_fruit_height_m or {})
        self.proximity_fraction = float(proximity_fraction)

    def associate(
        self,
        detections: list[Detection],
        targets: list[TrackTarget],
        depth_m: np.ndarray,
        K: np.ndarray,
        T_world_camera: np.ndarray,
    ) -> list[Match]:
        """Matches of this frame's detections to the targets, one-to-one, ordered by label."""
        depth = np.asarray(depth_m)
        if depth.ndim != 2:
            raise _bad(f"depth_m must be an (H, W) image, got {depth.shape}", "SIZE_MISMATCH")
        for detection in detections:
            if detection.mask.shape != depth.shape:
                raise _bad(
                    f"mask of label {detection.label} is {detection.mask.shape}, depth is "
                    f"{depth.shape}",
                    "SIZE_MISMATCH",
                )
        if len({d.label for d in detections}) != len(detections):
            raise _bad("two detections share a label", "DUPLICATE_LABEL")
        if len({t.submap_id for t in targets}) != len(targets):
            raise _bad("two targets share a submap id", "DUPLICATE_SUBMAP")
        K = _checked_intrinsics(K)
        T_world_camera = _checked_pose(T_world_camera, "T_world_camera")
        T_camera_world = np.eye(4)
        T_camera_world[:3, :3] = T_world_camera[:3, :3].T
        T_camera_world[:3, 3] = -T_world_camera[:3, :3].T @ T_world_camera[:3, 3]

        # 1. Render the targets of the classes detected here; unseen ones drop out.
        species = {d.species for d in detections}
        rendered = []
        for target in targets:
            if target.species in species:
                view = _render(target, K, T_camera_world, depth.shape)
                if view is not None:
                    view = self._visible_part(view, depth)
                    pixels = int(np.count_nonzero(view.mask))
                    if pixels >= self.min_overlap_pixels:
                        rendered.append((target, view, pixels))

        # 2. Score every same-class pair whose boxes overlap.
        pairs = []
        for detection in detections:
            for target, view, view_pixels in rendered:
                if target.species == detection.species:
                    pair = self._score(detection, target, view, view_pixels, depth)
                    if pair is not None:
                        pairs.append(pair)

        # 3. Greedy, best IoU first, one-to-one (ties broken by label, then submap id).
        matches = _greedy(pairs, lambda m: (-m.iou, m.label, m.submap_id))
        labels_taken = {m.label for m in matches}
        submaps_taken = {m.submap_id for m in matches}

        # 4. What is left: a fruit whose newly visible part the submap never saw.
        matches += self._proximity_matches(
            [d for d in detections if d.label not in labels_taken],
            [t for t in targets if t.submap_id not in submaps_taken],
            depth,
            K,
            T_world_camera,
        )
        return sorted(matches, key=lambda m: m.label)

    def _visible_part(self, view: RenderedTarget, depth: np.ndarray) -> RenderedTarget:
        """The rendered pixels not hidden by something measured in front of them: a submap
        behind a leaf or another fruit is compared with what the camera can see of it."""
        x0, y0, x1, y1 = view.box
        measured = depth[y0:y1, x0:x1]
        hidden = (measured > 0) & (measured < view.depth_m - np.float32(self.occlusion_margin_m))
        if not hidden.any():
            return view
        mask = view.mask & ~hidden
        return RenderedTarget(
            view.submap_id, view.box, mask, np.where(mask, view.depth_m, np.float32(np.inf))
        )

    def _proximity_matches(self, detections, targets, depth, K, T_world_camera) -> list[Match]:
        """Second stage, in 3D, for detections and submaps the first stage left unmatched.

        When a fruit hidden behind another turns a part to the camera that its submap never
        saw (parallax as the robot passes), its rendered silhouette and its mask no longer
        overlap, yet the new part lies right beside the old surface (3-4 cm on a synthetic
        row, against >= 10 cm for the neighbours). A detection joins the submap whose surface
        its points are nearest to (median) when that is within `proximity_fraction` of the
        species' largest height and both together still fit in one fruit (1.2 x that height,
        and at most MAX_EXTENT_GROWTH x the larger of the two: two fruits side by side do not).
        """
        if not detections or not targets or not self.max_fruit_height_m:
            return []
        from scipy.spatial import cKDTree

        pairs = []
        for detection in detections:
            height = self.max_fruit_height_m.get(detection.species)
            if height is None:
                continue
            points = _detection_points(detection, depth, K, T_world_camera, 0.5 * height)
            if len(points) < self.min_overlap_pixels:
                continue
            centre = points.mean(axis=0)
            for target in targets:
                surface = target.surface_world
                if target.species != detection.species or len(surface) == 0:
                    continue
                if np.linalg.norm(surface.mean(axis=0) - centre) > 1.2 * height:
                    continue
                distance = float(np.median(cKDTree(surface).query(points)[0]))
                if distance > self.proximity_fraction * height:
                    continue
                # Together they must still be one fruit: not above the species' size, and hardly
                # larger than the bigger of the two (a new part of the same fruit lies within
                # its extent; a neighbour adds its own: 1.00-1.06 against 1.07-1.59 measured).
                extent = np.ptp(np.vstack([surface, points]), axis=0).max()
                largest = max(np.ptp(surface, axis=0).max(), np.ptp(points, axis=0).max())
                if extent > 1.2 * height or extent > MAX_EXTENT_GROWTH * largest:
                    continue
                pairs.append(Match(detection.label, target.submap_id, 0.0, distance))
        return _greedy(pairs, lambda m: (m.depth_error_m, m.label, m.submap_id))

    def _score(
        self,
        detection: Detection,
        target: TrackTarget,
        view: RenderedTarget,
        view_pixels: int,
        depth: np.ndarray,
    ) -> Match | None:
        """The pair's Match if it is admissible, else None."""
        dx0, dy0, dx1, dy1 = detection.box
        rx0, ry0, rx1, ry1 = view.box
        x0, y0, x1, y1 = max(dx0, rx0), max(dy0, ry0), min(dx1, rx1), min(dy1, ry1)
        if x0 >= x1 or y0 >= y1:
            return None
        # |A ∩ B| needs only the boxes' intersection; |A| and |B| are known.
        predicted = np.asarray(detection.mask[y0:y1, x0:x1], dtype=bool)
        overlap = predicted & view.mask[y0 - ry0 : y1 - ry0, x0 - rx0 : x1 - rx0]
        shared = int(np.count_nonzero(overlap))
        if shared < self.min_overlap_pixels:
            return None
        iou = shared / (detection.pixels + view_pixels - shared)
        contained = (
            self.min_containment is not None and shared >= self.min_containment * detection.pixels
        )
        if iou < self.min_iou and not contained:
            return None
        measured = depth[y0:y1, x0:x1][overlap]
        expected = view.depth_m[y0 - ry0 : y1 - ry0, x0 - rx0 : x1 - rx0][overlap]
        valid = measured > 0
        if np.count_nonzero(valid) < self.min_overlap_pixels:
            return None
        error = float(np.median(np.abs(expected[valid] - measured[valid])))
        if not error <= self.depth_tolerance_voxels * target.voxel_m:
            return None
        return Match(
            label=detection.label, submap_id=target.submap_id, iou=iou, depth_error_m=error
        )
