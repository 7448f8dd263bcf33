from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class DType(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DTYPE_UNSPECIFIED: _ClassVar[DType]
    DTYPE_UINT8: _ClassVar[DType]
    DTYPE_UINT16: _ClassVar[DType]
    DTYPE_INT32: _ClassVar[DType]
    DTYPE_INT64: _ClassVar[DType]
    DTYPE_FLOAT32: _ClassVar[DType]
    DTYPE_FLOAT64: _ClassVar[DType]
    DTYPE_UINT32: _ClassVar[DType]

class ImageEncoding(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    IMAGE_ENCODING_UNSPECIFIED: _ClassVar[ImageEncoding]
    IMAGE_ENCODING_RAW: _ClassVar[ImageEncoding]
    IMAGE_ENCODING_PNG: _ClassVar[ImageEncoding]
    IMAGE_ENCODING_JPEG: _ClassVar[ImageEncoding]
DTYPE_UNSPECIFIED: DType
DTYPE_UINT8: DType
DTYPE_UINT16: DType
DTYPE_INT32: DType
DTYPE_INT64: DType
DTYPE_FLOAT32: DType
DTYPE_FLOAT64: DType
DTYPE_UINT32: DType
IMAGE_ENCODING_UNSPECIFIED: ImageEncoding
IMAGE_ENCODING_RAW: ImageEncoding
IMAGE_ENCODING_PNG: ImageEncoding
IMAGE_ENCODING_JPEG: ImageEncoding

class NDArray(_message.Message):
    __slots__ = ("dtype", "shape", "data")
    DTYPE_FIELD_NUMBER: _ClassVar[int]
    SHAPE_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    dtype: DType
    shape: _containers.RepeatedScalarFieldContainer[int]
    data: bytes
    def __init__(self, dtype: _Optional[_Union[DType, str]] = ..., shape: _Optional[_Iterable[int]] = ..., data: _Optional[bytes] = ...) -> None: ...

class Image(_message.Message):
    __slots__ = ("encoding", "raw", "encoded")
    ENCODING_FIELD_NUMBER: _ClassVar[int]
    RAW_FIELD_NUMBER: _ClassVar[int]
    ENCODED_FIELD_NUMBER: _ClassVar[int]
    encoding: ImageEncoding
    raw: NDArray
    encoded: bytes
    def __init__(self, encoding: _Optional[_Union[ImageEncoding, str]] = ..., raw: _Optional[_Union[NDArray, _Mapping]] = ..., encoded: _Optional[bytes] = ...) -> None: ...

class CameraIntrinsics(_message.Message):
    __slots__ = ("width", "height", "fx", "fy", "cx", "cy")
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    FX_FIELD_NUMBER: _ClassVar[int]
    FY_FIELD_NUMBER: _ClassVar[int]
    CX_FIELD_NUMBER: _ClassVar[int]
    CY_FIELD_NUMBER: _ClassVar[int]
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    def __init__(self, width: _Optional[int] = ..., height: _Optional[int] = ..., fx: _Optional[float] = ..., fy: _Optional[float] = ..., cx: _Optional[float] = ..., cy: _Optional[float] = ...) -> None: ...

class SE3(_message.Message):
    __slots__ = ("matrix",)
    MATRIX_FIELD_NUMBER: _ClassVar[int]
    matrix: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, matrix: _Optional[_Iterable[float]] = ...) -> None: ...

class Sim3(_message.Message):
    __slots__ = ("matrix",)
    MATRIX_FIELD_NUMBER: _ClassVar[int]
    matrix: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, matrix: _Optional[_Iterable[float]] = ...) -> None: ...

class Vector3(_message.Message):
    __slots__ = ("x", "y", "z")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class Mesh(_message.Message):
    __slots__ = ("vertices", "faces", "ply")
    VERTICES_FIELD_NUMBER: _ClassVar[int]
    FACES_FIELD_NUMBER: _ClassVar[int]
    PLY_FIELD_NUMBER: _ClassVar[int]
    vertices: NDArray
    faces: NDArray
    ply: bytes
    def __init__(self, vertices: _Optional[_Union[NDArray, _Mapping]] = ..., faces: _Optional[_Union[NDArray, _Mapping]] = ..., ply: _Optional[bytes] = ...) -> None: ...

class PriorInfo(_message.Message):
    __slots__ = ("species", "architecture", "latent_size", "clamp_distance_m", "radius_bound_m", "training_shapes", "training_set", "format_version", "species_definition_json")
    SPECIES_FIELD_NUMBER: _ClassVar[int]
    ARCHITECTURE_FIELD_NUMBER: _ClassVar[int]
    LATENT_SIZE_FIELD_NUMBER: _ClassVar[int]
    CLAMP_DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    RADIUS_BOUND_M_FIELD_NUMBER: _ClassVar[int]
    TRAINING_SHAPES_FIELD_NUMBER: _ClassVar[int]
    TRAINING_SET_FIELD_NUMBER: _ClassVar[int]
    FORMAT_VERSION_FIELD_NUMBER: _ClassVar[int]
    SPECIES_DEFINITION_JSON_FIELD_NUMBER: _ClassVar[int]
    species: str
    architecture: str
    latent_size: int
    clamp_distance_m: float
    radius_bound_m: float
    training_shapes: int
    training_set: str
    format_version: int
    species_definition_json: str
    def __init__(self, species: _Optional[str] = ..., architecture: _Optional[str] = ..., latent_size: _Optional[int] = ..., clamp_distance_m: _Optional[float] = ..., radius_bound_m: _Optional[float] = ..., training_shapes: _Optional[int] = ..., training_set: _Optional[str] = ..., format_version: _Optional[int] = ..., species_definition_json: _Optional[str] = ...) -> None: ...

class DiameterRange(_message.Message):
    __slots__ = ("min", "max", "fits")
    MIN_FIELD_NUMBER: _ClassVar[int]
    MAX_FIELD_NUMBER: _ClassVar[int]
    FITS_FIELD_NUMBER: _ClassVar[int]
    min: float
    max: float
    fits: int
    def __init__(self, min: _Optional[float] = ..., max: _Optional[float] = ..., fits: _Optional[int] = ...) -> None: ...

class FruitSize(_message.Message):
    __slots__ = ("height_m", "equatorial_diameter_m", "volume_m3", "volume_watertight", "mass_kg", "diameter_range_m")
    HEIGHT_M_FIELD_NUMBER: _ClassVar[int]
    EQUATORIAL_DIAMETER_M_FIELD_NUMBER: _ClassVar[int]
    VOLUME_M3_FIELD_NUMBER: _ClassVar[int]
    VOLUME_WATERTIGHT_FIELD_NUMBER: _ClassVar[int]
    MASS_KG_FIELD_NUMBER: _ClassVar[int]
    DIAMETER_RANGE_M_FIELD_NUMBER: _ClassVar[int]
    height_m: float
    equatorial_diameter_m: float
    volume_m3: float
    volume_watertight: bool
    mass_kg: float
    diameter_range_m: DiameterRange
    def __init__(self, height_m: _Optional[float] = ..., equatorial_diameter_m: _Optional[float] = ..., volume_m3: _Optional[float] = ..., volume_watertight: _Optional[bool] = ..., mass_kg: _Optional[float] = ..., diameter_range_m: _Optional[_Union[DiameterRange, _Mapping]] = ...) -> None: ...

class PoseSpread(_message.Message):
    __slots__ = ("axis_spread_deg", "centre_spread_m", "fits", "axis_determined")
    AXIS_SPREAD_DEG_FIELD_NUMBER: _ClassVar[int]
    CENTRE_SPREAD_M_FIELD_NUMBER: _ClassVar[int]
    FITS_FIELD_NUMBER: _ClassVar[int]
    AXIS_DETERMINED_FIELD_NUMBER: _ClassVar[int]
    axis_spread_deg: float
    centre_spread_m: float
    fits: int
    axis_determined: bool
    def __init__(self, axis_spread_deg: _Optional[float] = ..., centre_spread_m: _Optional[float] = ..., fits: _Optional[int] = ..., axis_determined: _Optional[bool] = ...) -> None: ...
