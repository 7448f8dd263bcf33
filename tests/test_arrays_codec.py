"""Array, image and transform codecs: round trips and the errors a caller sees."""

from __future__ import annotations

import numpy as np
import pytest
from completer_fixtures import png_header_only

from fruitmap.errors import InvalidArgumentError
from fruitmap.rpc import arrays
from fruitmap.rpc.image_header import encoded_image_size
from fruitmap.v1 import common_pb2


@pytest.mark.parametrize("dtype", ["uint8", "uint16", "int32", "int64", "float32", "float64"])
def test_ndarray_round_trip(dtype):
    values = (np.random.default_rng(0).random((4, 5, 3)) * 100).astype(dtype)
    back = arrays.ndarray_from_proto(arrays.ndarray_to_proto(values), "x")
    assert back.dtype == values.dtype and back.shape == values.shape
    np.testing.assert_array_equal(back, values)


def test_ndarray_byte_count_mismatch_is_named():
    message = arrays.ndarray_to_proto(np.zeros((10, 3), np.float32))
    message.shape[:] = [11, 3]
    with pytest.raises(InvalidArgumentError, match="points: shape") as error:
        arrays.ndarray_from_proto(message, "points")
    assert error.value.reason == "BAD_SHAPE"


def test_ndarray_rank_and_dtype_checks():
    message = arrays.ndarray_to_proto(np.zeros((10, 2), np.float32))
    with pytest.raises(InvalidArgumentError, match="last dimension 3"):
        arrays.ndarray_from_proto(message, "points", ndim=2, last_dim=3)
    with pytest.raises(InvalidArgumentError, match="not accepted") as error:
        arrays.ndarray_from_proto(message, "points", dtypes=("float64",))
    assert error.value.reason == "BAD_DTYPE"
    with pytest.raises(InvalidArgumentError, match="unspecified"):
        arrays.ndarray_from_proto(common_pb2.NDArray(), "points")


@pytest.mark.parametrize("encoding", ["raw", "png"])
def test_depth_image_round_trip_is_lossless(encoding):
    depth = (np.random.default_rng(1).random((48, 64)) * 4000).astype(np.uint16)
    back = arrays.image_from_proto(arrays.image_to_proto(depth, encoding), "depth")
    np.testing.assert_array_equal(back, depth)


def test_colour_png_round_trip_keeps_rgb_order():
    colour = np.zeros((8, 8, 3), np.uint8)
    colour[..., 0] = 200  # red
    back = arrays.image_from_proto(arrays.image_to_proto(colour, "png"), "color")
    np.testing.assert_array_equal(back, colour)


def test_undecodable_image_is_rejected():
    message = common_pb2.Image(encoding=common_pb2.IMAGE_ENCODING_PNG, encoded=b"not a png")
    with pytest.raises(InvalidArgumentError, match="depth: bytes are not a PNG or JPEG") as error:
        arrays.image_from_proto(message, "depth")
    assert error.value.reason == "BAD_IMAGE"
    # A valid header with the pixel data cut off passes the size check, then fails the
    # structure check that keeps libpng quiet (fruitmap/rpc/png_structure.py).
    png = arrays.image_to_proto(np.ones((30, 40), np.uint16), "png").encoded
    message = common_pb2.Image(encoding=common_pb2.IMAGE_ENCODING_PNG, encoded=png[:40])
    with pytest.raises(InvalidArgumentError, match="not a valid PNG") as error:
        arrays.image_from_proto(message, "depth")
    assert error.value.reason == "BAD_IMAGE"


@pytest.mark.parametrize("encoding", ["png", "jpeg"])
def test_image_size_is_read_from_the_header(encoding):
    image = np.zeros((37, 53), np.uint8)
    message = arrays.image_to_proto(image, encoding)
    assert encoded_image_size(message.encoded) == (37, 53)
    assert arrays.image_size_from_proto(message, "mask") == (37, 53)


def test_an_image_declaring_too_many_pixels_is_refused_before_decoding():
    # 20000 x 20000 would decode to 800 MB; a real PNG of zeros that size is only 0.78 MB.
    message = common_pb2.Image(
        encoding=common_pb2.IMAGE_ENCODING_PNG, encoded=png_header_only(20000, 20000)
    )
    with pytest.raises(InvalidArgumentError, match="20000 x 20000 pixels exceeds") as error:
        arrays.image_from_proto(message, "views[0].depth")
    assert error.value.reason == "IMAGE_TOO_LARGE"
    raw = common_pb2.Image(
        encoding=common_pb2.IMAGE_ENCODING_RAW,
        raw=common_pb2.NDArray(dtype=common_pb2.DTYPE_UINT16, shape=[5000, 5000], data=b""),
    )
    with pytest.raises(InvalidArgumentError) as error:
        arrays.image_from_proto(raw, "views[0].depth")
    assert error.value.reason == "IMAGE_TOO_LARGE"


def test_a_shape_whose_size_overflows_int64_is_a_shape_error():
    # 2^62 x 4 elements wrap to 0 bytes in int64 arithmetic, which the empty data would match.
    message = common_pb2.NDArray(dtype=common_pb2.DTYPE_UINT8, shape=[2**62, 4], data=b"")
    with pytest.raises(InvalidArgumentError) as error:
        arrays.ndarray_from_proto(message, "points")
    assert error.value.reason == "BAD_SHAPE"


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_se3_round_trip_and_not_a_rotation():
    T = np.eye(4)
    T[:3, :3] = rotation_z(0.3)
    T[:3, 3] = [1, 2, 3]
    np.testing.assert_allclose(arrays.se3_from_proto(arrays.se3_to_proto(T), "pose"), T)
    T[0, 0] = 2.0
    with pytest.raises(InvalidArgumentError, match="not a rotation") as error:
        arrays.se3_from_proto(arrays.se3_to_proto(T), "views[0].t_world_camera")
    assert error.value.reason == "NOT_A_ROTATION"
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(InvalidArgumentError, match="not a rotation"):
        arrays.se3_from_proto(arrays.se3_to_proto(mirror), "pose")


def test_transform_with_nan_or_wrong_length():
    with pytest.raises(InvalidArgumentError, match="16 values"):
        arrays.se3_from_proto(common_pb2.SE3(matrix=[1.0] * 12), "pose")
    T = np.eye(4)
    T[0, 3] = np.nan
    with pytest.raises(InvalidArgumentError, match="NaN") as error:
        arrays.se3_from_proto(arrays.se3_to_proto(T), "pose")
    assert error.value.reason == "NON_FINITE"


def test_sim3_accepts_scaled_rotations_only():
    T = np.eye(4)
    T[:3, :3] = 1.7 * rotation_z(1.0)
    np.testing.assert_allclose(arrays.sim3_from_proto(arrays.sim3_to_proto(T), "T"), T)
    T[:3, :3] = np.diag([1.0, 2.0, 3.0])
    with pytest.raises(InvalidArgumentError, match="scale x rotation"):
        arrays.sim3_from_proto(arrays.sim3_to_proto(T), "T")


def test_paper_preset_survives_the_wire_format():
    """Every preset override travels in CompletionParameters and comes back unchanged."""
    from fruitmap.completer.parameters import PRESETS
    from fruitmap.completer.request_codec import params_from_proto, params_to_proto

    for name, preset in PRESETS.items():
        params = preset.updated(rotation_hypotheses=7, relative_decrease_tolerance=0.01)
        back = params_from_proto(params_to_proto(params))
        assert back.overrides() == params.overrides(), name
        assert back == params, name
    assert PRESETS["paper"].foreground_pixels == 300
