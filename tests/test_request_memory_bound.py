"""The memory bound of one CompleteRequest (services/completer/request_memory.py): each of the
older limits alone stays below it, a request near both is refused with REQUEST_TOO_LARGE
before any image is decoded."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from completer_fixtures import sphere_input

from fruitmap.completer import request_memory
from fruitmap.completer.request_codec import (
    MAX_REQUEST_PIXELS,
    input_from_request,
    request_from_input,
)
from fruitmap.errors import InvalidArgumentError
from fruitmap.rpc import arrays
from fruitmap.rpc.server import ServerOptions
from fruitmap.v1 import common_pb2

FLOAT32_POINT_BYTES = 12


def test_each_older_limit_alone_is_within_the_bound():
    largest_view = 2 * arrays.MAX_IMAGE_PIXELS  # depth and mask at the one-image limit
    all_pixels = request_memory.MemoryEstimate(MAX_REQUEST_PIXELS, largest_view, 3000)
    message_of_points = ServerOptions().max_message_bytes // FLOAT32_POINT_BYTES
    all_points = request_memory.MemoryEstimate(0, 0, message_of_points)
    for estimate in (all_pixels, all_points):
        request_memory.check(estimate)
        assert estimate.bytes <= request_memory.MAX_REQUEST_MEMORY_BYTES


def _png_of_size(side: int) -> common_pb2.Image:
    ok, encoded = cv2.imencode(".png", np.zeros((side, side), np.uint16))
    assert ok
    return common_pb2.Image(encoding=common_pb2.IMAGE_ENCODING_PNG, encoded=encoded.tobytes())


def test_a_request_over_the_bound_is_refused_before_its_images_are_decoded(monkeypatch):
    request = request_from_input(sphere_input())
    side = 4096  # two views at the one-image limit: all the pixels a request may have
    for view in request.views:
        view.depth.CopyFrom(_png_of_size(side))
        view.mask.CopyFrom(_png_of_size(side))
        view.intrinsics.width = view.intrinsics.height = side
    views = request_memory.estimate_from_request(request, points=0).bytes
    needed = (request_memory.MAX_REQUEST_MEMORY_BYTES - views) // request_memory.BYTES_PER_POINT
    points = np.tile(sphere_input().points_world, (needed // 300 + 1000, 1))
    request.points.CopyFrom(arrays.ndarray_to_proto(points.astype(np.float32)))

    def no_decoding(*args, **kwargs):
        raise AssertionError("an image was decoded")

    monkeypatch.setattr(arrays, "image_from_proto", no_decoding)
    with pytest.raises(InvalidArgumentError) as caught:
        input_from_request(request)
    assert caught.value.reason == "REQUEST_TOO_LARGE"
    assert caught.value.metadata["limit_bytes"] == str(request_memory.MAX_REQUEST_MEMORY_BYTES)
    assert (
        f"{request_memory.MAX_REQUEST_MEMORY_BYTES // 2**20} MiB a request" in caught.value.message
    )


def test_the_test_fruit_is_far_below_the_bound():
    request = request_from_input(sphere_input())
    estimate = request_memory.estimate_from_request(request)
    assert estimate.points == len(sphere_input().points_world)
    assert estimate.bytes < request_memory.MAX_REQUEST_MEMORY_BYTES / 100
    input_from_request(request)
