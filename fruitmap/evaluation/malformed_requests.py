"""Malformed CompleteRequest bytes of seven kinds, made from one valid request, for the fuzz drill.

- corrupted: 1-3 corruptions of the message's fields (fruitmap.evaluation.request_corruptions:
  shapes, dtypes, encodings, extreme numbers, dropped or copied views);
- bit_flips: 1-20 random bytes of the serialised request replaced;
- truncated: the serialised request cut at a random byte;
- random_bytes: 0-10 000 random bytes;
- wire_tricks: protobuf wire-format traps (a length beyond the message, an 11-byte varint,
  groups nested past the decoder's recursion limit, reserved wire types, field number 0, a
  valid request with a garbage tail);
- oversized: fields over the API's limits (a 100 000-character species, a 1 MB request id,
  more views than allowed, images whose headers declare 20000 x 20000 pixels or more pixels
  together than allowed, points that claim 2^40 rows, intrinsics of 2^31 pixels);
- parameters: one CompletionParameters field set far out of its range (or NaN, Inf).
A request is a function of (seed, index) alone, so a run can be repeated in any order.
"""

from __future__ import annotations

import random
import struct

from fruitmap.evaluation.request_corruptions import corrupted
from fruitmap.v1 import completer_pb2

KINDS = (
    "corrupted",
    "bit_flips",
    "truncated",
    "random_bytes",
    "wire_tricks",
    "oversized",
    "parameters",
)
# Share of each kind in a drill: the field-level corruptions, the richest kind, most.
WEIGHTS = (4, 2, 2, 1, 1, 1, 1)

OUT_OF_RANGE_FLOATS = (-1.0, -1e300, 1e300, float("nan"), float("inf"), -float("inf"))
OUT_OF_RANGE_INTS = (0, 2**32 - 1, 1_000_000)
PNG_HEADER_END = 24  # signature (8), IHDR length (4), "IHDR" (4), width (4), height (4)


def request_for(seed: int, index: int, valid: completer_pb2.CompleteRequest) -> tuple[str, bytes]:
    """The `index`-th malformed request of a drill seeded `seed`: (kind, bytes)."""
    rng = random.Random(seed * 1_000_003 + index)
    kind = rng.choices(KINDS, WEIGHTS)[0]
    return kind, _MAKERS[kind](rng, valid)


def _corrupted(rng: random.Random, valid) -> bytes:
    return corrupted(rng, valid).SerializeToString()


def _bit_flips(rng: random.Random, valid) -> bytes:
    data = bytearray(valid.SerializeToString())
    for _ in range(rng.randint(1, 20)):
        data[rng.randrange(len(data))] = rng.randrange(256)
    return bytes(data)


def _truncated(rng: random.Random, valid) -> bytes:
    data = valid.SerializeToString()
    return data[: rng.randrange(len(data))]


def _random_bytes(rng: random.Random, valid) -> bytes:
    return rng.randbytes(rng.choice([0, 1, 2, 7, 64, 1000, 10_000]))


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _wire_tricks(rng: random.Random, valid) -> bytes:
    views_tag = (completer_pb2.CompleteRequest.VIEWS_FIELD_NUMBER << 3) | 2
    tricks = [
        _varint(views_tag) + _varint(2**31) + b"\x00" * 16,  # a length beyond the message
        b"\x08" + b"\xff" * 10 + b"\x01",  # a varint of 11 bytes
        b"\x0b" * rng.randint(101, 2000),  # start-groups nested past the recursion limit
        b"\x0e\x00\x00",  # wire type 6 (reserved)
        b"\x0f",  # wire type 7 (reserved)
        b"\x00\x01",  # field number 0
        valid.SerializeToString() + rng.randbytes(rng.randint(1, 64)),  # a garbage tail
    ]
    return rng.choice(tricks)


def _png_declaring(image, width: int, height: int) -> None:
    """Rewrites a PNG's header to declare width x height (the pixels stay the small ones)."""
    encoded = bytearray(image.encoded)
    encoded[PNG_HEADER_END - 8 : PNG_HEADER_END] = struct.pack(">II", width, height)
    image.encoded = bytes(encoded)


def _oversized(rng: random.Random, valid) -> bytes:
    request = completer_pb2.CompleteRequest()
    request.CopyFrom(valid)
    choice = rng.randrange(7)
    if choice == 0:
        request.species = "x" * 100_000
    elif choice == 1:
        request.request_id = "r" * 1_000_000
    elif choice == 2:
        while len(request.views) <= 32:  # MAX_VIEWS + 1
            request.views.add().CopyFrom(valid.views[0])
    elif choice == 3:
        _png_declaring(rng.choice(request.views).depth, 20_000, 20_000)
    elif choice == 4:
        for view in request.views:  # two views at the one-image limit each, then more
            _png_declaring(view.depth, 4096, 4096)
            _png_declaring(view.mask, 4096, 4096)
        while len(request.views) < 5:
            request.views.add().CopyFrom(request.views[0])
    elif choice == 5:
        del request.points.shape[:]
        request.points.shape.extend([2**40, 3])
    else:
        view = rng.choice(request.views)
        view.intrinsics.width = view.intrinsics.height = 2**31
    return request.SerializeToString()


def _parameters(rng: random.Random, valid) -> bytes:
    request = completer_pb2.CompleteRequest()
    request.CopyFrom(valid)
    field = rng.choice(request.parameters.DESCRIPTOR.fields)
    if field.type == field.TYPE_DOUBLE:
        value = rng.choice(OUT_OF_RANGE_FLOATS)
    elif field.type == field.TYPE_BOOL:
        value = rng.random() < 0.5  # in range, but off switches can leave nothing to fit
    else:
        value = rng.choice(OUT_OF_RANGE_INTS)
    setattr(request.parameters, field.name, value)
    return request.SerializeToString()


_MAKERS = {
    "corrupted": _corrupted,
    "bit_flips": _bit_flips,
    "truncated": _truncated,
    "random_bytes": _random_bytes,
    "wire_tricks": _wire_tricks,
    "oversized": _oversized,
    "parameters": _parameters,
}
