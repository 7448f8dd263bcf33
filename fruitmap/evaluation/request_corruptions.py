"""Random corruptions of a valid CompleteRequest: bytes, shapes, dtypes, encodings, extreme
numbers, NaN and Inf, dropped or copied views, out-of-range parameters.

`corrupted(rng, valid)` applies 1-3 of them to a copy of `valid`; the fuzz tests
(tests/test_completer_request_fuzz.py) and the fuzz drill (fruitmap.evaluation.completer_fuzz)
send what it makes. Seeded by the caller's `random.Random`, so a run can be repeated.
"""

from __future__ import annotations

import random

import numpy as np

from fruitmap.rpc import arrays
from fruitmap.v1 import common_pb2, completer_pb2

EXTREME_FLOATS = [0.0, -1.0, 1e-300, 1e300, float("nan"), float("inf"), -float("inf"), 3.0, 2e6]
EXTREME_INTS = [0, 1, 2, 3, 7, -1, 100_000, 2**31, 2**62, -(2**62)]


def _corrupt_array(rng: random.Random, array: common_pb2.NDArray) -> None:
    choice = rng.randrange(4)
    if choice == 0:
        array.dtype = rng.randrange(8)
    elif choice == 1:
        del array.shape[:]
        array.shape.extend(rng.choice(EXTREME_INTS) for _ in range(rng.randrange(5)))
    elif choice == 2:
        array.data = array.data[: rng.randrange(len(array.data) + 1)]
    else:
        data = bytearray(array.data)
        for _ in range(5):
            if data:
                data[rng.randrange(len(data))] = rng.randrange(256)
        array.data = bytes(data)


def _corrupt_image(rng: random.Random, image: common_pb2.Image) -> None:
    choice = rng.randrange(4)
    if choice == 0:
        image.encoding = rng.randrange(5)
    elif choice == 1:
        encoded = bytearray(image.encoded)
        for _ in range(rng.randrange(1, 20)):
            if encoded:
                encoded[rng.randrange(len(encoded))] = rng.randrange(256)
        image.encoded = bytes(encoded)
    elif choice == 2:
        image.encoded = image.encoded[: rng.randrange(len(image.encoded) + 1)]
    else:
        shape = [rng.choice([0, 1, 63, 64]) for _ in range(rng.randrange(1, 4))]
        dtype = rng.choice([np.uint8, np.uint16, np.float32, np.float64, np.int32])
        image.encoding = common_pb2.IMAGE_ENCODING_RAW
        image.raw.CopyFrom(arrays.ndarray_to_proto(np.zeros(shape, dtype)))
        if rng.random() < 0.5:
            _corrupt_array(rng, image.raw)


def _corrupt_view(rng: random.Random, view: completer_pb2.View) -> None:
    choice = rng.randrange(5)
    if choice == 0:
        _corrupt_image(rng, view.depth if rng.random() < 0.5 else view.mask)
    elif choice == 1:
        setattr(view.intrinsics, rng.choice(["fx", "fy", "cx", "cy"]), rng.choice(EXTREME_FLOATS))
    elif choice == 2:
        setattr(view.intrinsics, rng.choice(["width", "height"]), rng.choice([0, 1, 63, 65, 2**31]))
    elif choice == 3:
        matrix = list(view.t_world_camera.matrix)
        if rng.random() < 0.2:
            matrix = matrix[: rng.randrange(16)]
        elif matrix:
            matrix[rng.randrange(len(matrix))] = rng.choice(EXTREME_FLOATS)
        del view.t_world_camera.matrix[:]
        view.t_world_camera.matrix.extend(matrix)
    else:
        view.depth_scale = rng.choice(EXTREME_FLOATS)
        view.instance_id = rng.choice([0, 1, 255, 256, 2**32 - 1])


def _corrupt_parameter(rng: random.Random, parameters: completer_pb2.CompletionParameters) -> None:
    field = rng.choice(parameters.DESCRIPTOR.fields)
    if field.type == field.TYPE_DOUBLE:
        setattr(parameters, field.name, rng.choice(EXTREME_FLOATS))
    elif field.type == field.TYPE_BOOL:
        setattr(parameters, field.name, rng.random() < 0.5)
    else:
        setattr(parameters, field.name, rng.choice([0, 1, 2, 5, 64, 65, 1000, 100_000, 2**32 - 1]))


def corrupted(rng: random.Random, valid: completer_pb2.CompleteRequest):
    """A copy of `valid` with 1-3 random corruptions."""
    request = completer_pb2.CompleteRequest()
    request.CopyFrom(valid)
    for _ in range(rng.randrange(1, 4)):
        choice = rng.randrange(6)
        if choice == 0:
            _corrupt_array(rng, request.points)
        elif choice in (1, 2) and request.views:
            _corrupt_view(rng, rng.choice(request.views))
        elif choice == 3:
            _corrupt_parameter(rng, request.parameters)
        elif choice == 4:
            species = valid.species
            request.species = rng.choice(["", " ", species, species.upper(), "x" * 1000, "a\x00b"])
        elif request.views and rng.random() < 0.5:
            del request.views[rng.randrange(len(request.views))]
        elif request.views:
            request.views.add().CopyFrom(rng.choice(request.views))
    return request
