"""A broken PNG is BAD_IMAGE before OpenCV sees it (fruitmap/rpc/png_structure.py): libpng
would print a line to stderr for each one, past every rate limit. Valid PNGs of every colour
type, bit depth and interlacing still decode as before."""

from __future__ import annotations

import io
import random

import cv2
import numpy as np
import pytest
from PIL import Image

from fruitmap.errors import InvalidArgumentError
from fruitmap.rpc import arrays
from fruitmap.rpc.png_structure import check_png
from fruitmap.v1 import common_pb2

_rng = np.random.default_rng(0)
DEPTH = (_rng.random((40, 37)) * 65535).astype(np.uint16)


def _png(image: np.ndarray) -> bytes:
    ok, encoded = cv2.imencode(".png", image)
    assert ok
    return encoded.tobytes()


def _decoded(data: bytes) -> np.ndarray:
    message = common_pb2.Image(encoding=common_pb2.IMAGE_ENCODING_PNG, encoded=data)
    return arrays.image_from_proto(message, "image")


@pytest.mark.parametrize(
    "image",
    [
        DEPTH,
        (DEPTH > 30000).astype(np.uint8) * 255,
        (_rng.random((9, 11, 3)) * 255).astype(np.uint8),
        np.zeros((1, 1), np.uint16),
    ],
    ids=["uint16", "uint8", "rgb", "one pixel"],
)
def test_valid_pngs_pass_and_decode_unchanged(image):
    decoded = _decoded(_png(image))
    expected = cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if image.ndim == 3 else image
    assert np.array_equal(decoded, expected)


@pytest.mark.parametrize("interlace", [0, 1])
@pytest.mark.parametrize("mode", ["L", "I;16", "RGB", "P", "1"])
def test_pngs_of_other_encoders_pass_interlaced_or_not(mode, interlace):
    rgb = (_rng.random((23, 17, 3)) * 255).astype(np.uint8)
    image = Image.fromarray(rgb).convert(mode) if mode != "I;16" else Image.fromarray(DEPTH)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", interlace=interlace)
    check_png(buffer.getvalue(), "image")


def _damaged(rng: random.Random, data: bytes) -> bytes:
    damaged = bytearray(data)
    if rng.random() < 0.5:
        for _ in range(rng.randint(1, 20)):
            damaged[rng.randrange(len(damaged))] = rng.randrange(256)
        return bytes(damaged)
    return bytes(damaged[: rng.randrange(len(damaged))])


def test_damaged_pngs_are_bad_image_and_nothing_reaches_stderr(capfd):
    rng, good, refused = random.Random(0), _png(DEPTH), 0
    for _ in range(500):
        try:
            _decoded(_damaged(rng, good))
        except InvalidArgumentError as error:
            assert error.reason in ("BAD_IMAGE", "IMAGE_TOO_LARGE")  # a damaged header
            refused += 1
    assert refused > 400  # nearly every change breaks a CRC or the image data
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (lambda data: data[:-20], "runs past the data"),
        (lambda data: data[:40] + bytes([data[40] ^ 0xFF]) + data[41:], "CRC"),
    ],
    ids=["truncated", "flipped byte"],
)
def test_the_message_says_what_is_wrong(change, problem):
    with pytest.raises(InvalidArgumentError) as caught:
        check_png(change(_png(DEPTH)), "views[0].depth")
    assert problem in caught.value.message
    assert caught.value.message.startswith("views[0].depth: not a valid PNG")
