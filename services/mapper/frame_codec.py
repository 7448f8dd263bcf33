"""Frame messages to MapperFrames, every field checked and named in the error it raises.

What a robot sends (proto/fruitmap/v1/mapper.proto, Frame): colour as JPEG, PNG or raw RGB8;
depth as a 16-bit PNG or raw uint16 in sensor units (`depth_scale` units per metre, the
frame's or the session's) or raw float32 in metres; the instance labels as a 16-bit PNG or raw
uint16 with a class per label; T_world_camera; intrinsics (the frame's or the session's).
Image sizes are read from the headers before anything is decoded (fruitmap.rpc.arrays).
"""

from __future__ import annotations

import numpy as np

from fruitmap.errors import InvalidArgumentError
from fruitmap.mapper.frame import MapperFrame, depth_from_units
from fruitmap.rpc.arrays import (
    image_from_proto,
    image_size_from_proto,
    intrinsics_from_proto,
    se3_from_proto,
)
from fruitmap.v1 import common_pb2


def _bad(message: str, reason: str, field: str) -> InvalidArgumentError:
    return InvalidArgumentError(message, reason=reason, metadata={"field": field})


def _check_uint16(image: np.ndarray, field: str, reason: str, alternative: str) -> None:
    if image.dtype != np.uint16 or image.ndim != 2:
        raise _bad(
            f"{field} must be single-channel uint16{alternative}, got {image.dtype} {image.shape}",
            reason,
            field,
        )


def frame_from_proto(
    message, *, K: np.ndarray | None, size: tuple[int, int] | None, depth_scale: float
) -> MapperFrame:
    """The MapperFrame of a Frame message; `K`, `size` (height, width) and `depth_scale` are
    the session's, used where the frame carries none. PNGs get the chunk and CRC checks but not
    the inflate check of fruitmap.rpc.png_structure: at 15-60 frames a second per robot it
    would cost 12 ms a 640x480 frame, near half of the mapper's ingest."""
    if message.HasField("intrinsics"):
        K = intrinsics_from_proto(message.intrinsics, "frame.intrinsics")
        size = (int(message.intrinsics.height), int(message.intrinsics.width))
    if K is None or size is None:
        raise _bad(
            "frame.intrinsics: the frame has none and neither has its session",
            "BAD_INTRINSICS",
            "frame.intrinsics",
        )
    if not message.HasField("t_world_camera"):
        raise _bad("frame.t_world_camera is missing", "BAD_POSE", "frame.t_world_camera")
    T_world_camera = se3_from_proto(message.t_world_camera, "frame.t_world_camera")
    for name in ("depth", "instances"):
        if not message.HasField(name):
            raise _bad(f"frame.{name} is missing", "MISSING_IMAGE", f"frame.{name}")
    images = [("depth", message.depth), ("instances", message.instances)]
    if message.HasField("color"):
        images.append(("color", message.color))
    for name, image in images:
        found = image_size_from_proto(image, f"frame.{name}")
        if found != size:
            raise _bad(
                f"frame.{name} is {found[1]}x{found[0]}, the camera {size[1]}x{size[0]}",
                "SIZE_MISMATCH",
                f"frame.{name}",
            )
    depth = _depth(message, depth_scale)
    instances = image_from_proto(message.instances, "frame.instances", check_png_data=False)
    _check_uint16(instances, "frame.instances", "BAD_IMAGE", "")
    color = None
    if message.HasField("color"):
        color = image_from_proto(message.color, "frame.color", check_png_data=False)
        if color.dtype != np.uint8 or color.ndim != 3 or color.shape[2] != 3:
            raise _bad(
                f"frame.color must be RGB8, got {color.dtype} {color.shape}",
                "BAD_IMAGE",
                "frame.color",
            )
    return MapperFrame(
        index=int(message.index),
        timestamp_s=float(message.timestamp_s),
        K=K,
        T_world_camera=T_world_camera,
        depth_m=depth,
        instances=instances,
        instance_classes={int(k): str(v) for k, v in message.instance_classes.items()},
        color=color,
    )


def _depth(message, session_depth_scale: float) -> np.ndarray:
    depth = image_from_proto(message.depth, "frame.depth", check_png_data=False)
    if depth.dtype == np.float32 and message.depth.encoding == common_pb2.IMAGE_ENCODING_RAW:
        if depth.ndim != 2:
            raise _bad("frame.depth must be single-channel", "BAD_DEPTH", "frame.depth")
        return depth  # metres already
    scale = message.depth_scale or session_depth_scale
    _check_uint16(depth, "frame.depth", "BAD_DEPTH", " (sensor units) or raw float32 (metres)")
    try:
        return depth_from_units(depth, scale)
    except InvalidArgumentError as error:
        raise _bad(
            f"frame.depth_scale: {error.message}", error.reason, "frame.depth_scale"
        ) from None


def frame_to_proto(frame: MapperFrame, *, depth_scale: float = 1000.0, color: str = "jpeg"):
    """A Frame message of a MapperFrame (the client side; depth as a 16-bit PNG in units of
    1/depth_scale m, instances as a 16-bit PNG, colour as `color`: jpeg, png or raw)."""
    from fruitmap.rpc.arrays import image_to_proto, intrinsics_to_proto, se3_to_proto
    from fruitmap.v1 import mapper_pb2

    height, width = frame.depth_m.shape
    units = np.clip(np.round(frame.depth_m * depth_scale), 0, 65535).astype(np.uint16)
    message = mapper_pb2.Frame(
        index=frame.index,
        timestamp_s=frame.timestamp_s,
        intrinsics=intrinsics_to_proto(frame.K, width, height),
        t_world_camera=se3_to_proto(frame.T_world_camera),
        depth=image_to_proto(units, "png"),
        depth_scale=depth_scale,
        instances=image_to_proto(np.asarray(frame.instances, np.uint16), "png"),
    )
    if frame.color is not None:
        message.color.CopyFrom(image_to_proto(frame.color, color))
    for label, name in frame.instance_classes.items():
        message.instance_classes[int(label)] = name
    return message
