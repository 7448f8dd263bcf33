"""Malformed copies of valid Frame messages, one kind of fault each, for drills and tests.

Every kind makes a frame the mapper must reject (and say why): broken or mislabelled images,
sizes that disagree, poses that are not rigid or not finite, intrinsics and depth scales out of
range, missing fields, labels without a class and classes no species has.
"""

from __future__ import annotations

import random
import struct
import zlib

import numpy as np

from fruitmap.v1 import common_pb2, mapper_pb2


def _png_header(width: int, height: int) -> bytes:
    ihdr = b"IHDR" + struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    chunk = struct.pack(">I", 13) + ihdr + struct.pack(">I", zlib.crc32(ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk


def _gray8_png(height: int, width: int) -> bytes:
    import cv2

    return cv2.imencode(".png", np.zeros((height, width), np.uint8))[1].tobytes()


def _set_pose(message, index: int, value: float) -> None:
    message.t_world_camera.matrix[index] = value


KINDS = {
    "depth truncated": lambda m, r: m.depth.__setattr__("encoded", m.depth.encoded[:200]),
    "depth random bytes": lambda m, r: m.depth.__setattr__("encoded", r.randbytes(5000)),
    "instances random bytes": lambda m, r: m.instances.__setattr__("encoded", r.randbytes(900)),
    "color random bytes": lambda m, r: m.color.__setattr__("encoded", r.randbytes(3000)),
    "depth 8-bit": lambda m, r: m.depth.__setattr__(
        "encoded", _gray8_png(m.intrinsics.height, m.intrinsics.width)
    ),
    "instances 8-bit": lambda m, r: m.instances.__setattr__(
        "encoded", _gray8_png(m.intrinsics.height, m.intrinsics.width)
    ),
    "color gray": lambda m, r: m.color.__setattr__(
        "encoded", _gray8_png(m.intrinsics.height, m.intrinsics.width)
    ),
    "width disagrees": lambda m, r: m.intrinsics.__setattr__("width", m.intrinsics.width - 1),
    "image too large": lambda m, r: m.depth.__setattr__("encoded", _png_header(100_000, 90_000)),
    "raw depth wrong size": lambda m, r: m.depth.CopyFrom(
        common_pb2.Image(
            encoding=common_pb2.IMAGE_ENCODING_RAW,
            raw=common_pb2.NDArray(dtype=common_pb2.DTYPE_UINT16, shape=[4, 4], data=b"\0" * 30),
        )
    ),
    "encoding unspecified": lambda m, r: m.instances.__setattr__("encoding", 0),
    "pose NaN": lambda m, r: _set_pose(m, r.randrange(12), float("nan")),
    "pose Inf": lambda m, r: _set_pose(m, r.randrange(12), float("inf")),
    "pose scaled": lambda m, r: [
        _set_pose(m, i, 1.3 * m.t_world_camera.matrix[i]) for i in (0, 5, 10)
    ],
    "pose last row": lambda m, r: _set_pose(m, 14, 0.5),
    "pose 15 values": lambda m, r: m.t_world_camera.matrix.pop(),
    "pose missing": lambda m, r: m.ClearField("t_world_camera"),
    "depth missing": lambda m, r: m.ClearField("depth"),
    "instances missing": lambda m, r: m.ClearField("instances"),
    "fx zero": lambda m, r: m.intrinsics.__setattr__("fx", 0.0),
    "fy NaN": lambda m, r: m.intrinsics.__setattr__("fy", float("nan")),
    "cx huge": lambda m, r: m.intrinsics.__setattr__("cx", 1e9),
    "depth scale negative": lambda m, r: m.__setattr__("depth_scale", -1000.0),
    "depth scale NaN": lambda m, r: m.__setattr__("depth_scale", float("nan")),
    "depth in mm as metres": lambda m, r: m.__setattr__("depth_scale", 1.0),
    "timestamp NaN": lambda m, r: m.__setattr__("timestamp_s", float("nan")),
}
# Only for frames that show fruits (labels present).
LABEL_KINDS = {
    "labels without a class": lambda m, r: m.instance_classes.clear(),
    "unknown class": lambda m, r: m.instance_classes.update(
        dict.fromkeys(m.instance_classes, "banana")
    ),
}


def _has_labels(message) -> bool:
    import cv2

    image = cv2.imdecode(np.frombuffer(message.instances.encoded, np.uint8), cv2.IMREAD_UNCHANGED)
    return image is not None and bool(np.any(image))


def corrupt(message: mapper_pb2.Frame, kind: str, rng: random.Random) -> mapper_pb2.Frame:
    """A malformed copy of `message`."""
    bad = mapper_pb2.Frame()
    bad.CopyFrom(message)
    (KINDS | LABEL_KINDS)[kind](bad, rng)
    return bad


def corrupted_stream(
    valid: list[mapper_pb2.Frame], count: int, seed: int = 0
) -> tuple[list[mapper_pb2.Frame], list[str]]:
    """The valid frames with `count` malformed copies inserted before their originals (same
    sequence number: a rejected frame does not take the number, so the original still counts),
    and the kind of each malformed frame in order."""
    rng = random.Random(seed)
    shows_fruit = [_has_labels(m) for m in valid]
    per_frame: dict[int, list[str]] = {}
    for _ in range(count):
        index = rng.randrange(len(valid))
        kinds = list(KINDS) + (list(LABEL_KINDS) if shows_fruit[index] else [])
        per_frame.setdefault(index, []).append(rng.choice(kinds))
    stream, order = [], []
    for index, message in enumerate(valid):
        for kind in per_frame.get(index, []):
            stream.append(corrupt(message, kind, rng))
            order.append(kind)
        stream.append(message)
    return stream, order
