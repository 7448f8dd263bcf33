"""One RGB-D frame as the mapper takes it, and the checks a frame must pass before it touches
the map (a rejected frame changes nothing; the next one is integrated as usual)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from fruitmap.errors import InvalidArgumentError
from fruitmap.species import SPECIES, species_by_class

# Depth farther than this for most valid pixels is not a greenhouse row seen in metres: it is
# depth in another unit (millimetres read as metres gives 400-1300 "m").
MAX_PLAUSIBLE_MEDIAN_DEPTH_M = 20.0


@dataclass
class MapperFrame:
    """A frame of the robot's stream: pose, intrinsics, depth, the segmenter's instances."""

    index: int  # the robot's sequence number
    timestamp_s: float
    K: np.ndarray  # (3, 3) pinhole matrix, pixels
    T_world_camera: np.ndarray  # (4, 4) rigid
    depth_m: np.ndarray  # (H, W) float32 along the optical axis, 0 = no measurement
    instances: np.ndarray  # (H, W) uint16 per-frame labels, 0 = none
    instance_classes: dict[int, str] = field(default_factory=dict)  # label -> segmenter class
    color: np.ndarray | None = None  # (H, W, 3) uint8 RGB


def _bad(message: str, reason: str, **metadata) -> InvalidArgumentError:
    return InvalidArgumentError(message, reason=reason, metadata=metadata)


def depth_from_units(depth_units: np.ndarray, depth_scale: float) -> np.ndarray:
    """Metres from a uint16 depth image in sensor units (`depth_scale` units per metre)."""
    if not (np.isfinite(depth_scale) and depth_scale > 0):
        raise _bad(
            f"depth_scale must be a positive number of depth units per metre, got {depth_scale}",
            "BAD_DEPTH_SCALE",
        )
    depth_units = np.asarray(depth_units)
    if depth_units.dtype != np.uint16 or depth_units.ndim != 2:
        raise _bad(
            f"depth must be a (H, W) uint16 image, got {depth_units.dtype} {depth_units.shape}",
            "BAD_DEPTH",
        )
    return depth_units.astype(np.float32) / np.float32(depth_scale)


# Segmenter class -> species of the shipped definitions' segmenter_classes (a species' own name
# is always one of its classes); a Mapper uses its own table (species_table.py).
CLASS_SPECIES = species_by_class(SPECIES.values())


def species_for_class(name: str, classes: Mapping[str, str] | None = None) -> str:
    """The species segmenter class `name` means, by `classes` (default: the shipped species'
    definitions; a mapper passes its SpeciesTable's); UNKNOWN_CLASS names the known classes."""
    classes = CLASS_SPECIES if classes is None else classes
    if name in classes:
        return classes[name]
    raise _bad(
        f"unknown instance class {name[:100]!r}; known: {', '.join(sorted(classes))}",
        "UNKNOWN_CLASS",
        instance_class=name[:100],
    )


def _check_intrinsics(K: np.ndarray) -> None:
    if K.shape != (3, 3) or not np.isfinite(K).all():
        raise _bad(f"K must be a finite 3x3 matrix, got shape {K.shape}", "BAD_INTRINSICS")
    if not (K[0, 0] > 0 and K[1, 1] > 0) or not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise _bad("K needs fx, fy > 0 and a last row (0, 0, 1)", "BAD_INTRINSICS")


def _check_pose(T: np.ndarray) -> None:
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise _bad("T_world_camera must be a finite 4x4 matrix", "BAD_POSE")
    R = T[:3, :3]
    rigid = np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9) and np.allclose(
        R.T @ R, np.eye(3), atol=1e-4
    )
    if not rigid or np.linalg.det(R) <= 0:
        raise _bad("T_world_camera must be rigid (a rotation and a translation)", "BAD_POSE")


def _check_depth(depth: np.ndarray) -> None:
    if depth.ndim != 2 or depth.size == 0 or not np.issubdtype(depth.dtype, np.floating):
        raise _bad(
            f"depth_m must be a (H, W) float image in metres, got {depth.dtype} {depth.shape}",
            "BAD_DEPTH",
        )
    if not np.isfinite(depth).all() or (depth < 0).any():
        raise _bad("depth_m must be finite and >= 0 (0 = no measurement)", "BAD_DEPTH")
    # Every 8th pixel each way is plenty for a median (0.04 ms instead of 1.2 ms).
    sample = depth[::8, ::8]
    valid = sample[sample > 0]
    if len(valid) and float(np.median(valid)) > MAX_PLAUSIBLE_MEDIAN_DEPTH_M:
        raise _bad(
            f"median depth {float(np.median(valid)):.0f} m: depth in another unit than metres "
            "(millimetres?); give the depth_scale of the sensor's units",
            "BAD_DEPTH_SCALE",
        )


def validate_frame(frame: MapperFrame, classes: Mapping[str, str] | None = None) -> dict[int, str]:
    """{label: species} of the frame's instances by `classes` (segmenter class -> species;
    default: the shipped species'), or a typed error naming what is wrong."""
    if not np.isfinite(frame.timestamp_s):
        raise _bad("timestamp_s must be finite", "BAD_TIMESTAMP")
    _check_intrinsics(np.asarray(frame.K, dtype=np.float64))
    _check_pose(np.asarray(frame.T_world_camera, dtype=np.float64))
    depth = np.asarray(frame.depth_m)
    _check_depth(depth)
    instances = np.asarray(frame.instances)
    if instances.dtype != np.uint16 or instances.shape != depth.shape:
        raise _bad(
            f"instances {instances.dtype} {instances.shape} must be uint16 of the depth's size "
            f"{depth.shape}",
            "SIZE_MISMATCH",
        )
    if frame.color is not None:
        color = np.asarray(frame.color)
        if color.dtype != np.uint8 or color.shape != (*depth.shape, 3):
            raise _bad(
                f"color {color.dtype} {color.shape} must be uint8 (H, W, 3) of the depth's size "
                f"{depth.shape}",
                "SIZE_MISMATCH",
            )
    labels = np.flatnonzero(np.bincount(instances.ravel()))  # faster than unique on uint16
    labels = labels[labels > 0]
    missing = [int(label) for label in labels if int(label) not in frame.instance_classes]
    if missing:
        raise _bad(
            f"instance labels without a class: {missing[:20]}", "MISSING_CLASS", labels=missing[:20]
        )
    return {
        int(label): species_for_class(frame.instance_classes[int(label)], classes)
        for label in labels
    }


def frame_from_sequence(sequence, index: int) -> MapperFrame:
    """Frame `index` of a sequence folder (fruitmap.sequence.Sequence) as a MapperFrame."""
    frame = sequence[index]
    return MapperFrame(
        index=frame.index,
        timestamp_s=frame.timestamp,
        K=sequence.camera.K,
        T_world_camera=frame.T_world_camera,
        depth_m=frame.depth_m,
        instances=frame.instances,
        instance_classes=sequence.instance_classes,
        color=frame.color,
    )
