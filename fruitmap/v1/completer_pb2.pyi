from fruitmap.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class CompletionStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    COMPLETION_STATUS_UNSPECIFIED: _ClassVar[CompletionStatus]
    COMPLETION_STATUS_CONVERGED: _ClassVar[CompletionStatus]
    COMPLETION_STATUS_MAX_ITERATIONS: _ClassVar[CompletionStatus]
    COMPLETION_STATUS_IMPLAUSIBLE: _ClassVar[CompletionStatus]
COMPLETION_STATUS_UNSPECIFIED: CompletionStatus
COMPLETION_STATUS_CONVERGED: CompletionStatus
COMPLETION_STATUS_MAX_ITERATIONS: CompletionStatus
COMPLETION_STATUS_IMPLAUSIBLE: CompletionStatus

class View(_message.Message):
    __slots__ = ("intrinsics", "t_world_camera", "depth", "depth_scale", "mask", "instance_id")
    INTRINSICS_FIELD_NUMBER: _ClassVar[int]
    T_WORLD_CAMERA_FIELD_NUMBER: _ClassVar[int]
    DEPTH_FIELD_NUMBER: _ClassVar[int]
    DEPTH_SCALE_FIELD_NUMBER: _ClassVar[int]
    MASK_FIELD_NUMBER: _ClassVar[int]
    INSTANCE_ID_FIELD_NUMBER: _ClassVar[int]
    intrinsics: _common_pb2.CameraIntrinsics
    t_world_camera: _common_pb2.SE3
    depth: _common_pb2.Image
    depth_scale: float
    mask: _common_pb2.Image
    instance_id: int
    def __init__(self, intrinsics: _Optional[_Union[_common_pb2.CameraIntrinsics, _Mapping]] = ..., t_world_camera: _Optional[_Union[_common_pb2.SE3, _Mapping]] = ..., depth: _Optional[_Union[_common_pb2.Image, _Mapping]] = ..., depth_scale: _Optional[float] = ..., mask: _Optional[_Union[_common_pb2.Image, _Mapping]] = ..., instance_id: _Optional[int] = ...) -> None: ...

class CompletionParameters(_message.Message):
    __slots__ = ("surface_weight", "depth_weight", "mask_weight", "latent_weight", "max_iterations", "surface_points", "foreground_pixels", "background_pixels", "ray_samples", "occlusion_threshold_m", "surface_noise_m", "mesh_resolution_m", "damping", "seed", "use_surface_term", "use_depth_term", "use_mask_term", "use_latent_term", "rotation_hypotheses", "relative_decrease_tolerance", "restart_below_coverage", "restart_rotations", "max_contradicted_excess", "spread_below_coverage", "max_axis_spread_deg")
    SURFACE_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    DEPTH_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    MASK_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    LATENT_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    MAX_ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    SURFACE_POINTS_FIELD_NUMBER: _ClassVar[int]
    FOREGROUND_PIXELS_FIELD_NUMBER: _ClassVar[int]
    BACKGROUND_PIXELS_FIELD_NUMBER: _ClassVar[int]
    RAY_SAMPLES_FIELD_NUMBER: _ClassVar[int]
    OCCLUSION_THRESHOLD_M_FIELD_NUMBER: _ClassVar[int]
    SURFACE_NOISE_M_FIELD_NUMBER: _ClassVar[int]
    MESH_RESOLUTION_M_FIELD_NUMBER: _ClassVar[int]
    DAMPING_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    USE_SURFACE_TERM_FIELD_NUMBER: _ClassVar[int]
    USE_DEPTH_TERM_FIELD_NUMBER: _ClassVar[int]
    USE_MASK_TERM_FIELD_NUMBER: _ClassVar[int]
    USE_LATENT_TERM_FIELD_NUMBER: _ClassVar[int]
    ROTATION_HYPOTHESES_FIELD_NUMBER: _ClassVar[int]
    RELATIVE_DECREASE_TOLERANCE_FIELD_NUMBER: _ClassVar[int]
    RESTART_BELOW_COVERAGE_FIELD_NUMBER: _ClassVar[int]
    RESTART_ROTATIONS_FIELD_NUMBER: _ClassVar[int]
    MAX_CONTRADICTED_EXCESS_FIELD_NUMBER: _ClassVar[int]
    SPREAD_BELOW_COVERAGE_FIELD_NUMBER: _ClassVar[int]
    MAX_AXIS_SPREAD_DEG_FIELD_NUMBER: _ClassVar[int]
    surface_weight: float
    depth_weight: float
    mask_weight: float
    latent_weight: float
    max_iterations: int
    surface_points: int
    foreground_pixels: int
    background_pixels: int
    ray_samples: int
    occlusion_threshold_m: float
    surface_noise_m: float
    mesh_resolution_m: float
    damping: float
    seed: int
    use_surface_term: bool
    use_depth_term: bool
    use_mask_term: bool
    use_latent_term: bool
    rotation_hypotheses: int
    relative_decrease_tolerance: float
    restart_below_coverage: float
    restart_rotations: int
    max_contradicted_excess: float
    spread_below_coverage: float
    max_axis_spread_deg: float
    def __init__(self, surface_weight: _Optional[float] = ..., depth_weight: _Optional[float] = ..., mask_weight: _Optional[float] = ..., latent_weight: _Optional[float] = ..., max_iterations: _Optional[int] = ..., surface_points: _Optional[int] = ..., foreground_pixels: _Optional[int] = ..., background_pixels: _Optional[int] = ..., ray_samples: _Optional[int] = ..., occlusion_threshold_m: _Optional[float] = ..., surface_noise_m: _Optional[float] = ..., mesh_resolution_m: _Optional[float] = ..., damping: _Optional[float] = ..., seed: _Optional[int] = ..., use_surface_term: _Optional[bool] = ..., use_depth_term: _Optional[bool] = ..., use_mask_term: _Optional[bool] = ..., use_latent_term: _Optional[bool] = ..., rotation_hypotheses: _Optional[int] = ..., relative_decrease_tolerance: _Optional[float] = ..., restart_below_coverage: _Optional[float] = ..., restart_rotations: _Optional[int] = ..., max_contradicted_excess: _Optional[float] = ..., spread_below_coverage: _Optional[float] = ..., max_axis_spread_deg: _Optional[float] = ...) -> None: ...

class CompleteRequest(_message.Message):
    __slots__ = ("species", "points", "views", "parameters", "include_ply", "request_id")
    SPECIES_FIELD_NUMBER: _ClassVar[int]
    POINTS_FIELD_NUMBER: _ClassVar[int]
    VIEWS_FIELD_NUMBER: _ClassVar[int]
    PARAMETERS_FIELD_NUMBER: _ClassVar[int]
    INCLUDE_PLY_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    species: str
    points: _common_pb2.NDArray
    views: _containers.RepeatedCompositeFieldContainer[View]
    parameters: CompletionParameters
    include_ply: bool
    request_id: str
    def __init__(self, species: _Optional[str] = ..., points: _Optional[_Union[_common_pb2.NDArray, _Mapping]] = ..., views: _Optional[_Iterable[_Union[View, _Mapping]]] = ..., parameters: _Optional[_Union[CompletionParameters, _Mapping]] = ..., include_ply: _Optional[bool] = ..., request_id: _Optional[str] = ...) -> None: ...

class Timings(_message.Message):
    __slots__ = ("total_s", "initialise_s", "optimise_s", "mesh_s")
    TOTAL_S_FIELD_NUMBER: _ClassVar[int]
    INITIALISE_S_FIELD_NUMBER: _ClassVar[int]
    OPTIMISE_S_FIELD_NUMBER: _ClassVar[int]
    MESH_S_FIELD_NUMBER: _ClassVar[int]
    total_s: float
    initialise_s: float
    optimise_s: float
    mesh_s: float
    def __init__(self, total_s: _Optional[float] = ..., initialise_s: _Optional[float] = ..., optimise_s: _Optional[float] = ..., mesh_s: _Optional[float] = ...) -> None: ...

class CompleteResponse(_message.Message):
    __slots__ = ("request_id", "species", "t_world_object", "scale", "latent", "mesh", "status", "status_message", "iterations", "converged", "term_costs", "cost_history", "timings", "observed_fraction", "contradicted_fraction", "points_contradicted_fraction", "size", "pose_spread")
    class TermCostsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    SPECIES_FIELD_NUMBER: _ClassVar[int]
    T_WORLD_OBJECT_FIELD_NUMBER: _ClassVar[int]
    SCALE_FIELD_NUMBER: _ClassVar[int]
    LATENT_FIELD_NUMBER: _ClassVar[int]
    MESH_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    STATUS_MESSAGE_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    CONVERGED_FIELD_NUMBER: _ClassVar[int]
    TERM_COSTS_FIELD_NUMBER: _ClassVar[int]
    COST_HISTORY_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_FIELD_NUMBER: _ClassVar[int]
    OBSERVED_FRACTION_FIELD_NUMBER: _ClassVar[int]
    CONTRADICTED_FRACTION_FIELD_NUMBER: _ClassVar[int]
    POINTS_CONTRADICTED_FRACTION_FIELD_NUMBER: _ClassVar[int]
    SIZE_FIELD_NUMBER: _ClassVar[int]
    POSE_SPREAD_FIELD_NUMBER: _ClassVar[int]
    request_id: str
    species: str
    t_world_object: _common_pb2.Sim3
    scale: float
    latent: _containers.RepeatedScalarFieldContainer[float]
    mesh: _common_pb2.Mesh
    status: CompletionStatus
    status_message: str
    iterations: int
    converged: bool
    term_costs: _containers.ScalarMap[str, float]
    cost_history: _containers.RepeatedScalarFieldContainer[float]
    timings: Timings
    observed_fraction: float
    contradicted_fraction: float
    points_contradicted_fraction: float
    size: _common_pb2.FruitSize
    pose_spread: _common_pb2.PoseSpread
    def __init__(self, request_id: _Optional[str] = ..., species: _Optional[str] = ..., t_world_object: _Optional[_Union[_common_pb2.Sim3, _Mapping]] = ..., scale: _Optional[float] = ..., latent: _Optional[_Iterable[float]] = ..., mesh: _Optional[_Union[_common_pb2.Mesh, _Mapping]] = ..., status: _Optional[_Union[CompletionStatus, str]] = ..., status_message: _Optional[str] = ..., iterations: _Optional[int] = ..., converged: _Optional[bool] = ..., term_costs: _Optional[_Mapping[str, float]] = ..., cost_history: _Optional[_Iterable[float]] = ..., timings: _Optional[_Union[Timings, _Mapping]] = ..., observed_fraction: _Optional[float] = ..., contradicted_fraction: _Optional[float] = ..., points_contradicted_fraction: _Optional[float] = ..., size: _Optional[_Union[_common_pb2.FruitSize, _Mapping]] = ..., pose_spread: _Optional[_Union[_common_pb2.PoseSpread, _Mapping]] = ...) -> None: ...

class ListPriorsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListPriorsResponse(_message.Message):
    __slots__ = ("priors",)
    PRIORS_FIELD_NUMBER: _ClassVar[int]
    priors: _containers.RepeatedCompositeFieldContainer[_common_pb2.PriorInfo]
    def __init__(self, priors: _Optional[_Iterable[_Union[_common_pb2.PriorInfo, _Mapping]]] = ...) -> None: ...

class GetServerInfoRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class GetServerInfoResponse(_message.Message):
    __slots__ = ("package_version", "api_version", "max_concurrent_requests", "active_requests", "device", "torch_threads")
    PACKAGE_VERSION_FIELD_NUMBER: _ClassVar[int]
    API_VERSION_FIELD_NUMBER: _ClassVar[int]
    MAX_CONCURRENT_REQUESTS_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_REQUESTS_FIELD_NUMBER: _ClassVar[int]
    DEVICE_FIELD_NUMBER: _ClassVar[int]
    TORCH_THREADS_FIELD_NUMBER: _ClassVar[int]
    package_version: str
    api_version: str
    max_concurrent_requests: int
    active_requests: int
    device: str
    torch_threads: int
    def __init__(self, package_version: _Optional[str] = ..., api_version: _Optional[str] = ..., max_concurrent_requests: _Optional[int] = ..., active_requests: _Optional[int] = ..., device: _Optional[str] = ..., torch_threads: _Optional[int] = ...) -> None: ...
