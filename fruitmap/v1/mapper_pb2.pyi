from fruitmap.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class SessionState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SESSION_STATE_UNSPECIFIED: _ClassVar[SessionState]
    SESSION_STATE_OPEN: _ClassVar[SessionState]
    SESSION_STATE_CLOSING: _ClassVar[SessionState]
    SESSION_STATE_CLOSED: _ClassVar[SessionState]

class FrameStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FRAME_STATUS_UNSPECIFIED: _ClassVar[FrameStatus]
    FRAME_STATUS_INTEGRATED: _ClassVar[FrameStatus]
    FRAME_STATUS_REJECTED: _ClassVar[FrameStatus]
    FRAME_STATUS_DUPLICATE: _ClassVar[FrameStatus]

class FruitStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FRUIT_STATUS_UNSPECIFIED: _ClassVar[FruitStatus]
    FRUIT_STATUS_TRACKING: _ClassVar[FruitStatus]
    FRUIT_STATUS_FROZEN: _ClassVar[FruitStatus]
    FRUIT_STATUS_COMPLETING: _ClassVar[FruitStatus]
    FRUIT_STATUS_COMPLETED: _ClassVar[FruitStatus]
    FRUIT_STATUS_IMPLAUSIBLE: _ClassVar[FruitStatus]
    FRUIT_STATUS_FAILED: _ClassVar[FruitStatus]

class ExportFormat(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    EXPORT_FORMAT_UNSPECIFIED: _ClassVar[ExportFormat]
    EXPORT_FORMAT_JSON: _ClassVar[ExportFormat]
    EXPORT_FORMAT_CSV: _ClassVar[ExportFormat]
    EXPORT_FORMAT_ZIP: _ClassVar[ExportFormat]
SESSION_STATE_UNSPECIFIED: SessionState
SESSION_STATE_OPEN: SessionState
SESSION_STATE_CLOSING: SessionState
SESSION_STATE_CLOSED: SessionState
FRAME_STATUS_UNSPECIFIED: FrameStatus
FRAME_STATUS_INTEGRATED: FrameStatus
FRAME_STATUS_REJECTED: FrameStatus
FRAME_STATUS_DUPLICATE: FrameStatus
FRUIT_STATUS_UNSPECIFIED: FruitStatus
FRUIT_STATUS_TRACKING: FruitStatus
FRUIT_STATUS_FROZEN: FruitStatus
FRUIT_STATUS_COMPLETING: FruitStatus
FRUIT_STATUS_COMPLETED: FruitStatus
FRUIT_STATUS_IMPLAUSIBLE: FruitStatus
FRUIT_STATUS_FAILED: FruitStatus
EXPORT_FORMAT_UNSPECIFIED: ExportFormat
EXPORT_FORMAT_JSON: ExportFormat
EXPORT_FORMAT_CSV: ExportFormat
EXPORT_FORMAT_ZIP: ExportFormat

class Session(_message.Message):
    __slots__ = ("session_id", "robot_id", "state", "frames_integrated", "fruits_total", "fruits_completed", "fruits_pending", "created_unix_s", "last_frame_index", "fruits_failed", "frames_rejected", "map_settings", "checkpoint_unix_s", "fruits_tracking")
    class MapSettingsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: str
        def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    ROBOT_ID_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    FRAMES_INTEGRATED_FIELD_NUMBER: _ClassVar[int]
    FRUITS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    FRUITS_COMPLETED_FIELD_NUMBER: _ClassVar[int]
    FRUITS_PENDING_FIELD_NUMBER: _ClassVar[int]
    CREATED_UNIX_S_FIELD_NUMBER: _ClassVar[int]
    LAST_FRAME_INDEX_FIELD_NUMBER: _ClassVar[int]
    FRUITS_FAILED_FIELD_NUMBER: _ClassVar[int]
    FRAMES_REJECTED_FIELD_NUMBER: _ClassVar[int]
    MAP_SETTINGS_FIELD_NUMBER: _ClassVar[int]
    CHECKPOINT_UNIX_S_FIELD_NUMBER: _ClassVar[int]
    FRUITS_TRACKING_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    robot_id: str
    state: SessionState
    frames_integrated: int
    fruits_total: int
    fruits_completed: int
    fruits_pending: int
    created_unix_s: float
    last_frame_index: int
    fruits_failed: int
    frames_rejected: int
    map_settings: _containers.ScalarMap[str, str]
    checkpoint_unix_s: float
    fruits_tracking: int
    def __init__(self, session_id: _Optional[str] = ..., robot_id: _Optional[str] = ..., state: _Optional[_Union[SessionState, str]] = ..., frames_integrated: _Optional[int] = ..., fruits_total: _Optional[int] = ..., fruits_completed: _Optional[int] = ..., fruits_pending: _Optional[int] = ..., created_unix_s: _Optional[float] = ..., last_frame_index: _Optional[int] = ..., fruits_failed: _Optional[int] = ..., frames_rejected: _Optional[int] = ..., map_settings: _Optional[_Mapping[str, str]] = ..., checkpoint_unix_s: _Optional[float] = ..., fruits_tracking: _Optional[int] = ...) -> None: ...

class CreateSessionRequest(_message.Message):
    __slots__ = ("session_id", "robot_id", "intrinsics", "depth_scale", "map_settings")
    class MapSettingsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: str
        def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    ROBOT_ID_FIELD_NUMBER: _ClassVar[int]
    INTRINSICS_FIELD_NUMBER: _ClassVar[int]
    DEPTH_SCALE_FIELD_NUMBER: _ClassVar[int]
    MAP_SETTINGS_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    robot_id: str
    intrinsics: _common_pb2.CameraIntrinsics
    depth_scale: float
    map_settings: _containers.ScalarMap[str, str]
    def __init__(self, session_id: _Optional[str] = ..., robot_id: _Optional[str] = ..., intrinsics: _Optional[_Union[_common_pb2.CameraIntrinsics, _Mapping]] = ..., depth_scale: _Optional[float] = ..., map_settings: _Optional[_Mapping[str, str]] = ...) -> None: ...

class CreateSessionResponse(_message.Message):
    __slots__ = ("session",)
    SESSION_FIELD_NUMBER: _ClassVar[int]
    session: Session
    def __init__(self, session: _Optional[_Union[Session, _Mapping]] = ...) -> None: ...

class GetSessionRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class GetSessionResponse(_message.Message):
    __slots__ = ("session",)
    SESSION_FIELD_NUMBER: _ClassVar[int]
    session: Session
    def __init__(self, session: _Optional[_Union[Session, _Mapping]] = ...) -> None: ...

class ListSessionsRequest(_message.Message):
    __slots__ = ("page_size", "page_token")
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    page_size: int
    page_token: str
    def __init__(self, page_size: _Optional[int] = ..., page_token: _Optional[str] = ...) -> None: ...

class ListSessionsResponse(_message.Message):
    __slots__ = ("sessions", "next_page_token")
    SESSIONS_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    sessions: _containers.RepeatedCompositeFieldContainer[Session]
    next_page_token: str
    def __init__(self, sessions: _Optional[_Iterable[_Union[Session, _Mapping]]] = ..., next_page_token: _Optional[str] = ...) -> None: ...

class CloseSessionRequest(_message.Message):
    __slots__ = ("session_id", "wait_for_completion")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    WAIT_FOR_COMPLETION_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    wait_for_completion: bool
    def __init__(self, session_id: _Optional[str] = ..., wait_for_completion: _Optional[bool] = ...) -> None: ...

class CloseSessionResponse(_message.Message):
    __slots__ = ("session",)
    SESSION_FIELD_NUMBER: _ClassVar[int]
    session: Session
    def __init__(self, session: _Optional[_Union[Session, _Mapping]] = ...) -> None: ...

class Frame(_message.Message):
    __slots__ = ("index", "timestamp_s", "intrinsics", "t_world_camera", "color", "depth", "depth_scale", "instances", "instance_classes")
    class InstanceClassesEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: int
        value: str
        def __init__(self, key: _Optional[int] = ..., value: _Optional[str] = ...) -> None: ...
    INDEX_FIELD_NUMBER: _ClassVar[int]
    TIMESTAMP_S_FIELD_NUMBER: _ClassVar[int]
    INTRINSICS_FIELD_NUMBER: _ClassVar[int]
    T_WORLD_CAMERA_FIELD_NUMBER: _ClassVar[int]
    COLOR_FIELD_NUMBER: _ClassVar[int]
    DEPTH_FIELD_NUMBER: _ClassVar[int]
    DEPTH_SCALE_FIELD_NUMBER: _ClassVar[int]
    INSTANCES_FIELD_NUMBER: _ClassVar[int]
    INSTANCE_CLASSES_FIELD_NUMBER: _ClassVar[int]
    index: int
    timestamp_s: float
    intrinsics: _common_pb2.CameraIntrinsics
    t_world_camera: _common_pb2.SE3
    color: _common_pb2.Image
    depth: _common_pb2.Image
    depth_scale: float
    instances: _common_pb2.Image
    instance_classes: _containers.ScalarMap[int, str]
    def __init__(self, index: _Optional[int] = ..., timestamp_s: _Optional[float] = ..., intrinsics: _Optional[_Union[_common_pb2.CameraIntrinsics, _Mapping]] = ..., t_world_camera: _Optional[_Union[_common_pb2.SE3, _Mapping]] = ..., color: _Optional[_Union[_common_pb2.Image, _Mapping]] = ..., depth: _Optional[_Union[_common_pb2.Image, _Mapping]] = ..., depth_scale: _Optional[float] = ..., instances: _Optional[_Union[_common_pb2.Image, _Mapping]] = ..., instance_classes: _Optional[_Mapping[int, str]] = ...) -> None: ...

class StreamFramesRequest(_message.Message):
    __slots__ = ("session_id", "frame")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    frame: Frame
    def __init__(self, session_id: _Optional[str] = ..., frame: _Optional[_Union[Frame, _Mapping]] = ...) -> None: ...

class LabelFruit(_message.Message):
    __slots__ = ("label", "fruit_id")
    LABEL_FIELD_NUMBER: _ClassVar[int]
    FRUIT_ID_FIELD_NUMBER: _ClassVar[int]
    label: int
    fruit_id: int
    def __init__(self, label: _Optional[int] = ..., fruit_id: _Optional[int] = ...) -> None: ...

class StreamFramesResponse(_message.Message):
    __slots__ = ("frame_index", "status", "message", "fruits_tracked", "new_fruit_ids", "frozen_fruit_ids", "integrate_s", "label_fruits", "reason")
    FRAME_INDEX_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    FRUITS_TRACKED_FIELD_NUMBER: _ClassVar[int]
    NEW_FRUIT_IDS_FIELD_NUMBER: _ClassVar[int]
    FROZEN_FRUIT_IDS_FIELD_NUMBER: _ClassVar[int]
    INTEGRATE_S_FIELD_NUMBER: _ClassVar[int]
    LABEL_FRUITS_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    frame_index: int
    status: FrameStatus
    message: str
    fruits_tracked: int
    new_fruit_ids: _containers.RepeatedScalarFieldContainer[int]
    frozen_fruit_ids: _containers.RepeatedScalarFieldContainer[int]
    integrate_s: float
    label_fruits: _containers.RepeatedCompositeFieldContainer[LabelFruit]
    reason: str
    def __init__(self, frame_index: _Optional[int] = ..., status: _Optional[_Union[FrameStatus, str]] = ..., message: _Optional[str] = ..., fruits_tracked: _Optional[int] = ..., new_fruit_ids: _Optional[_Iterable[int]] = ..., frozen_fruit_ids: _Optional[_Iterable[int]] = ..., integrate_s: _Optional[float] = ..., label_fruits: _Optional[_Iterable[_Union[LabelFruit, _Mapping]]] = ..., reason: _Optional[str] = ...) -> None: ...

class Fruit(_message.Message):
    __slots__ = ("session_id", "fruit_id", "species", "status", "status_message", "t_world_object", "scale", "latent", "observations", "centre", "mesh", "observed_fraction", "contradicted_fraction", "points_contradicted_fraction", "iterations", "completion_s", "updated_unix_s", "size", "pose_spread")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    FRUIT_ID_FIELD_NUMBER: _ClassVar[int]
    SPECIES_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    STATUS_MESSAGE_FIELD_NUMBER: _ClassVar[int]
    T_WORLD_OBJECT_FIELD_NUMBER: _ClassVar[int]
    SCALE_FIELD_NUMBER: _ClassVar[int]
    LATENT_FIELD_NUMBER: _ClassVar[int]
    OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    CENTRE_FIELD_NUMBER: _ClassVar[int]
    MESH_FIELD_NUMBER: _ClassVar[int]
    OBSERVED_FRACTION_FIELD_NUMBER: _ClassVar[int]
    CONTRADICTED_FRACTION_FIELD_NUMBER: _ClassVar[int]
    POINTS_CONTRADICTED_FRACTION_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    COMPLETION_S_FIELD_NUMBER: _ClassVar[int]
    UPDATED_UNIX_S_FIELD_NUMBER: _ClassVar[int]
    SIZE_FIELD_NUMBER: _ClassVar[int]
    POSE_SPREAD_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    fruit_id: int
    species: str
    status: FruitStatus
    status_message: str
    t_world_object: _common_pb2.Sim3
    scale: float
    latent: _containers.RepeatedScalarFieldContainer[float]
    observations: int
    centre: _common_pb2.Vector3
    mesh: _common_pb2.Mesh
    observed_fraction: float
    contradicted_fraction: float
    points_contradicted_fraction: float
    iterations: int
    completion_s: float
    updated_unix_s: float
    size: _common_pb2.FruitSize
    pose_spread: _common_pb2.PoseSpread
    def __init__(self, session_id: _Optional[str] = ..., fruit_id: _Optional[int] = ..., species: _Optional[str] = ..., status: _Optional[_Union[FruitStatus, str]] = ..., status_message: _Optional[str] = ..., t_world_object: _Optional[_Union[_common_pb2.Sim3, _Mapping]] = ..., scale: _Optional[float] = ..., latent: _Optional[_Iterable[float]] = ..., observations: _Optional[int] = ..., centre: _Optional[_Union[_common_pb2.Vector3, _Mapping]] = ..., mesh: _Optional[_Union[_common_pb2.Mesh, _Mapping]] = ..., observed_fraction: _Optional[float] = ..., contradicted_fraction: _Optional[float] = ..., points_contradicted_fraction: _Optional[float] = ..., iterations: _Optional[int] = ..., completion_s: _Optional[float] = ..., updated_unix_s: _Optional[float] = ..., size: _Optional[_Union[_common_pb2.FruitSize, _Mapping]] = ..., pose_spread: _Optional[_Union[_common_pb2.PoseSpread, _Mapping]] = ...) -> None: ...

class ListFruitsRequest(_message.Message):
    __slots__ = ("session_id", "page_size", "page_token", "species", "statuses")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    SPECIES_FIELD_NUMBER: _ClassVar[int]
    STATUSES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    page_size: int
    page_token: str
    species: str
    statuses: _containers.RepeatedScalarFieldContainer[FruitStatus]
    def __init__(self, session_id: _Optional[str] = ..., page_size: _Optional[int] = ..., page_token: _Optional[str] = ..., species: _Optional[str] = ..., statuses: _Optional[_Iterable[_Union[FruitStatus, str]]] = ...) -> None: ...

class ListFruitsResponse(_message.Message):
    __slots__ = ("fruits", "next_page_token", "total_size")
    FRUITS_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    TOTAL_SIZE_FIELD_NUMBER: _ClassVar[int]
    fruits: _containers.RepeatedCompositeFieldContainer[Fruit]
    next_page_token: str
    total_size: int
    def __init__(self, fruits: _Optional[_Iterable[_Union[Fruit, _Mapping]]] = ..., next_page_token: _Optional[str] = ..., total_size: _Optional[int] = ...) -> None: ...

class GetFruitRequest(_message.Message):
    __slots__ = ("session_id", "fruit_id", "include_mesh")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    FRUIT_ID_FIELD_NUMBER: _ClassVar[int]
    INCLUDE_MESH_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    fruit_id: int
    include_mesh: bool
    def __init__(self, session_id: _Optional[str] = ..., fruit_id: _Optional[int] = ..., include_mesh: _Optional[bool] = ...) -> None: ...

class GetFruitResponse(_message.Message):
    __slots__ = ("fruit",)
    FRUIT_FIELD_NUMBER: _ClassVar[int]
    fruit: Fruit
    def __init__(self, fruit: _Optional[_Union[Fruit, _Mapping]] = ...) -> None: ...

class ExportMapRequest(_message.Message):
    __slots__ = ("session_id", "format")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    FORMAT_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    format: ExportFormat
    def __init__(self, session_id: _Optional[str] = ..., format: _Optional[_Union[ExportFormat, str]] = ...) -> None: ...

class ExportMapResponse(_message.Message):
    __slots__ = ("chunk", "filename", "total_bytes")
    CHUNK_FIELD_NUMBER: _ClassVar[int]
    FILENAME_FIELD_NUMBER: _ClassVar[int]
    TOTAL_BYTES_FIELD_NUMBER: _ClassVar[int]
    chunk: bytes
    filename: str
    total_bytes: int
    def __init__(self, chunk: _Optional[bytes] = ..., filename: _Optional[str] = ..., total_bytes: _Optional[int] = ...) -> None: ...

class WatchFruitsRequest(_message.Message):
    __slots__ = ("session_id", "include_existing")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    INCLUDE_EXISTING_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    include_existing: bool
    def __init__(self, session_id: _Optional[str] = ..., include_existing: _Optional[bool] = ...) -> None: ...

class WatchFruitsResponse(_message.Message):
    __slots__ = ("fruit",)
    FRUIT_FIELD_NUMBER: _ClassVar[int]
    fruit: Fruit
    def __init__(self, fruit: _Optional[_Union[Fruit, _Mapping]] = ...) -> None: ...
