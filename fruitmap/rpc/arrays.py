"""Conversion between numpy arrays / images / transforms and their fruitmap.v1 messages.

Every decoder validates what it reads and raises InvalidArgumentError naming the field, so a
servicer can pass a client's message straight in and get an actionable error back.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from fruitmap.errors import InvalidArgumentError
from fruitmap.rpc.image_header import PNG_SIGNATURE, encoded_image_size
from fruitmap.rpc.png_structure import check_png
from fruitmap.v1 import common_pb2

# Largest image accepted (4096 x 4096): above a 4K camera's full frame, far above the fruit
# crops a completer gets. A decoded uint16 image this size is 32 MiB.
MAX_IMAGE_PIXELS = 4096 * 4096

_DTYPES = {
    common_pb2.DTYPE_UINT8: np.dtype("<u1"),
    common_pb2.DTYPE_UINT16: np.dtype("<u2"),
    common_pb2.DTYPE_UINT32: np.dtype("<u4"),
    common_pb2.DTYPE_INT32: np.dtype("<i4"),
    common_pb2.DTYPE_INT64: np.dtype("<i8"),
    common_pb2.DTYPE_FLOAT32: np.dtype("<f4"),
    common_pb2.DTYPE_FLOAT64: np.dtype("<f8"),
}
_DTYPE_CODES = {dtype.newbyteorder("="): code for code, dtype in _DTYPES.items()}


def ndarray_to_proto(array: np.ndarray) -> common_pb2.NDArray:
    """Packs an array as little-endian C-order bytes with its dtype and shape."""
    array = np.asarray(array)
    code = _DTYPE_CODES.get(array.dtype.newbyteorder("="))
    if code is None:
        raise InvalidArgumentError(f"dtype {array.dtype} cannot be sent", reason="BAD_DTYPE")
    data = np.ascontiguousarray(array, dtype=_DTYPES[code]).tobytes()
    return common_pb2.NDArray(dtype=code, shape=list(array.shape), data=data)


def ndarray_from_proto(
    message: common_pb2.NDArray,
    field: str,
    *,
    dtypes: tuple[str, ...] | None = None,
    ndim: int | None = None,
    last_dim: int | None = None,
) -> np.ndarray:
    """Unpacks an NDArray, checking dtype, byte count and (optionally) rank and last dimension."""
    if message.dtype not in _DTYPES:
        raise InvalidArgumentError(f"{field}: dtype is unspecified or unknown", reason="BAD_DTYPE")
    dtype = _DTYPES[message.dtype]
    if dtypes is not None and dtype.name not in dtypes:
        raise InvalidArgumentError(
            f"{field}: dtype {dtype.name} not accepted (accepted: {', '.join(dtypes)})",
            reason="BAD_DTYPE",
        )
    shape = tuple(int(n) for n in message.shape)
    if any(n < 0 for n in shape):
        raise InvalidArgumentError(
            f"{field}: negative dimension in shape {shape}", reason="BAD_SHAPE"
        )
    if ndim is not None and len(shape) != ndim:
        raise InvalidArgumentError(
            f"{field}: expected {ndim} dimensions, got shape {shape}", reason="BAD_SHAPE"
        )
    if last_dim is not None and (not shape or shape[-1] != last_dim):
        raise InvalidArgumentError(
            f"{field}: expected last dimension {last_dim}, got shape {shape}", reason="BAD_SHAPE"
        )
    expected = math.prod(shape) * dtype.itemsize  # Python ints: a huge shape cannot wrap
    if len(message.data) != expected:
        raise InvalidArgumentError(
            f"{field}: shape {shape} of {dtype.name} needs {expected} bytes, "
            f"got {len(message.data)}",
            reason="BAD_SHAPE",
        )
    return np.frombuffer(message.data, dtype=dtype).reshape(shape).astype(dtype.newbyteorder("="))


def image_to_proto(
    image: np.ndarray, encoding: str = "png", jpeg_quality: int = 90
) -> common_pb2.Image:
    """Encodes an image (H x W, or H x W x 3 RGB) as raw bytes, PNG or JPEG."""
    image = np.asarray(image)
    if encoding == "raw":
        return common_pb2.Image(encoding=common_pb2.IMAGE_ENCODING_RAW, raw=ndarray_to_proto(image))
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    if encoding == "png":
        ok, buffer = cv2.imencode(".png", bgr)
        code = common_pb2.IMAGE_ENCODING_PNG
    elif encoding == "jpeg":
        ok, buffer = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
        code = common_pb2.IMAGE_ENCODING_JPEG
    else:
        raise InvalidArgumentError(f"unknown image encoding {encoding!r}", reason="BAD_ENCODING")
    if not ok:
        raise InvalidArgumentError(f"could not encode a {image.dtype} image as {encoding}")
    return common_pb2.Image(encoding=code, encoded=buffer.tobytes())


def image_size_from_proto(message: common_pb2.Image, field: str) -> tuple[int, int]:
    """(height, width) of an Image message without decoding it.

    Raises InvalidArgumentError: BAD_ENCODING, BAD_SHAPE (raw with other than 2 or 3
    dimensions), BAD_IMAGE (encoded bytes that are not a PNG or JPEG), IMAGE_TOO_LARGE (more
    than MAX_IMAGE_PIXELS).
    """
    if message.encoding == common_pb2.IMAGE_ENCODING_RAW:
        shape = tuple(int(n) for n in message.raw.shape)
        if len(shape) not in (2, 3):
            raise InvalidArgumentError(
                f"{field}: an image has 2 or 3 dimensions, got shape {shape}",
                reason="BAD_SHAPE",
            )
        if any(n < 0 for n in shape):
            raise InvalidArgumentError(
                f"{field}: negative dimension in shape {shape}", reason="BAD_SHAPE"
            )
        size = shape[:2]
    elif message.encoding in (common_pb2.IMAGE_ENCODING_PNG, common_pb2.IMAGE_ENCODING_JPEG):
        data = message.encoded  # each read of a bytes field copies it: read once
        if not data:
            raise InvalidArgumentError(f"{field}: encoded image is empty", reason="BAD_IMAGE")
        size = encoded_image_size(data)
        if size is None or min(size) <= 0:
            raise InvalidArgumentError(
                f"{field}: bytes are not a PNG or JPEG image with a valid header",
                reason="BAD_IMAGE",
            )
    else:
        raise InvalidArgumentError(f"{field}: image encoding is unspecified", reason="BAD_ENCODING")
    height, width = size
    if height * width > MAX_IMAGE_PIXELS:
        raise InvalidArgumentError(
            f"{field}: {height} x {width} pixels exceeds the {MAX_IMAGE_PIXELS} pixels accepted "
            "per image; crop the view to the fruit's box",
            reason="IMAGE_TOO_LARGE",
        )
    return height, width


def image_from_proto(
    message: common_pb2.Image, field: str, *, check_png_data: bool = True
) -> np.ndarray:
    """Decodes an Image message to H x W (or H x W x 3 RGB) keeping its bit depth.

    The size is checked from the header first (image_size_from_proto), so an image that would
    decode to more than MAX_IMAGE_PIXELS is refused before any allocation. A PNG's structure is
    checked before OpenCV sees it (fruitmap.rpc.png_structure), its compressed data too unless
    `check_png_data` is False (the mapper's frames: that check costs as much again as decoding).
    """
    image_size_from_proto(message, field)  # also rejects an unspecified encoding
    if message.encoding == common_pb2.IMAGE_ENCODING_RAW:
        return ndarray_from_proto(message.raw, f"{field}.raw")
    encoded = message.encoded
    if encoded.startswith(PNG_SIGNATURE):
        # a broken PNG would make libpng print a line to stderr, past our log's rate limit
        check_png(encoded, field, image_data=check_png_data)
    buffer = np.frombuffer(encoded, dtype=np.uint8)  # PNG or JPEG
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InvalidArgumentError(f"{field}: bytes are not a decodable image", reason="BAD_IMAGE")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return image


def _matrix_from(values, field: str) -> np.ndarray:
    if len(values) != 16:
        raise InvalidArgumentError(
            f"{field}: a transform has 16 values (4x4 row-major), got {len(values)}",
            reason="BAD_TRANSFORM",
        )
    matrix = np.asarray(values, dtype=np.float64).reshape(4, 4)
    if not np.all(np.isfinite(matrix)):
        raise InvalidArgumentError(f"{field}: contains NaN or Inf", reason="NON_FINITE")
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise InvalidArgumentError(f"{field}: last row must be 0 0 0 1", reason="BAD_TRANSFORM")
    return matrix


def se3_from_proto(message: common_pb2.SE3, field: str, tolerance: float = 1e-4) -> np.ndarray:
    """A 4x4 rigid transform; rejects a rotation block that is not a rotation."""
    matrix = _matrix_from(message.matrix, field)
    rotation = matrix[:3, :3]
    with np.errstate(over="ignore", invalid="ignore"):  # huge entries give Inf or NaN: rejected
        error = np.abs(rotation @ rotation.T - np.eye(3)).max()
        det = np.linalg.det(rotation)
    if not (error <= tolerance and det > 0):  # written so that NaN fails
        raise InvalidArgumentError(
            f"{field}: rotation block is not a rotation (|R R^T - I| = {error:.2g}, "
            f"det = {det:.4g})",
            reason="NOT_A_ROTATION",
        )
    return matrix


def sim3_from_proto(message: common_pb2.Sim3, field: str, tolerance: float = 1e-4) -> np.ndarray:
    """A 4x4 similarity transform (rotation block = scale x R with scale > 0)."""
    matrix = _matrix_from(message.matrix, field)
    block = matrix[:3, :3]
    with np.errstate(over="ignore", invalid="ignore"):
        scale = np.cbrt(np.linalg.det(block))
    if not (scale > 0 and np.isfinite(scale)):
        raise InvalidArgumentError(
            f"{field}: scale must be positive and finite", reason="BAD_TRANSFORM"
        )
    rotation = block / scale
    with np.errstate(over="ignore", invalid="ignore"):
        error = np.abs(rotation @ rotation.T - np.eye(3)).max()
    if not error <= tolerance:  # written so that NaN fails
        raise InvalidArgumentError(
            f"{field}: rotation block is not scale x rotation", reason="NOT_A_ROTATION"
        )
    return matrix


def se3_to_proto(matrix: np.ndarray) -> common_pb2.SE3:
    return common_pb2.SE3(matrix=np.asarray(matrix, dtype=np.float64).reshape(16).tolist())


def sim3_to_proto(matrix: np.ndarray) -> common_pb2.Sim3:
    return common_pb2.Sim3(matrix=np.asarray(matrix, dtype=np.float64).reshape(16).tolist())


# Bounds on focal lengths and principal point (pixels): far beyond any real camera or crop,
# near enough that pixel arithmetic can neither overflow nor divide by ~0.
FOCAL_RANGE_PX = (1.0, 1e6)
MAX_PRINCIPAL_POINT_PX = 1e6


def intrinsics_from_proto(message: common_pb2.CameraIntrinsics, field: str) -> np.ndarray:
    """The 3x3 pinhole matrix K; rejects focal lengths outside [1, 1e6] px, a principal point
    beyond +-1e6 px, and NaN or Inf."""
    values = np.array([message.fx, message.fy, message.cx, message.cy], dtype=np.float64)
    low, high = FOCAL_RANGE_PX
    if (
        not np.all(np.isfinite(values))
        or not (low <= message.fx <= high and low <= message.fy <= high)
        or max(abs(message.cx), abs(message.cy)) > MAX_PRINCIPAL_POINT_PX
    ):
        raise InvalidArgumentError(
            f"{field}: focal lengths must lie in [{low:g}, {high:g}] px and the principal point "
            f"within +-{MAX_PRINCIPAL_POINT_PX:g} px, got fx, fy, cx, cy = {values.tolist()}",
            reason="BAD_INTRINSICS",
        )
    return np.array([[message.fx, 0.0, message.cx], [0.0, message.fy, message.cy], [0.0, 0.0, 1.0]])


def intrinsics_to_proto(K: np.ndarray, width: int, height: int) -> common_pb2.CameraIntrinsics:
    return common_pb2.CameraIntrinsics(
        width=int(width),
        height=int(height),
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
    )


def mesh_to_proto(vertices: np.ndarray, faces: np.ndarray, ply: bytes = b"") -> common_pb2.Mesh:
    return common_pb2.Mesh(
        vertices=ndarray_to_proto(np.asarray(vertices, dtype=np.float32)),
        faces=ndarray_to_proto(np.asarray(faces, dtype=np.int32)),
        ply=ply,
    )


def mesh_from_proto(message: common_pb2.Mesh, field: str) -> tuple[np.ndarray, np.ndarray]:
    vertices = ndarray_from_proto(
        message.vertices, f"{field}.vertices", dtypes=("float32", "float64"), ndim=2, last_dim=3
    )
    faces = ndarray_from_proto(
        message.faces, f"{field}.faces", dtypes=("int32", "int64", "uint32"), ndim=2, last_dim=3
    )
    return vertices, faces
