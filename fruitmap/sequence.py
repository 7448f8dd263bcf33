"""The sequence folder: a robot run as files (design brief Sec. 2), read and written here only.

```
SEQ/camera.json            {"width","height","fx","fy","cx","cy","depth_scale"}
SEQ/poses.txt              TUM lines `timestamp tx ty tz qx qy qz qw` (T_world_camera)
SEQ/color/000000.png       RGB8
SEQ/depth/000000.png       uint16, depth along the optical axis x depth_scale; 0 = no measurement
SEQ/instances/000000.png   uint16 per-frame instance label, 0 = none (the segmenter's output)
SEQ/instances.json         {"<label>": {"class": "sweet_pepper"}, ...}
SEQ/groundtruth/           optional, synthetic data only (see docs/sequences.md):
    fruits.json            list of {id, species, T_world_object, scale, mesh, centre, ...}
    meshes/<id>.ply        true fruit meshes, WORLD frame, metres
    frame_labels.json      per frame: {"<label>": true fruit id or null (false positive)}
    poses_true.txt         true T_world_camera (TUM), when poses.txt holds noisy odometry
```

Camera frame is OpenCV's (x right, y down, z forward); world z is up.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fruitmap.errors import InvalidArgumentError

CAMERA_FILE = "camera.json"
POSES_FILE = "poses.txt"
INSTANCE_CLASSES_FILE = "instances.json"
COLOR_DIR, DEPTH_DIR, INSTANCES_DIR = "color", "depth", "instances"
GROUNDTRUTH_DIR = "groundtruth"
GT_FRUITS_FILE = "fruits.json"
GT_FRAME_LABELS_FILE = "frame_labels.json"
GT_POSES_FILE = "poses_true.txt"
DEFAULT_DEPTH_SCALE = 1000.0


def frame_name(index: int) -> str:
    """File stem of frame `index` (six digits, zero padded)."""
    return f"{index:06d}"


def _bad(path: Path, what: str, reason: str = "INVALID_SEQUENCE") -> InvalidArgumentError:
    return InvalidArgumentError(f"{path}: {what}", reason=reason, metadata={"file": str(path)})


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise _bad(path, "missing", reason="SEQUENCE_FILE_MISSING")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise _bad(path, f"not valid JSON ({error})") from None


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; `depth_scale`: depth PNG units per metre (1000 = mm)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float = DEFAULT_DEPTH_SCALE

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy, self.depth_scale)
        if self.width <= 0 or self.height <= 0 or not all(np.isfinite(v) for v in values):
            raise InvalidArgumentError(f"invalid camera intrinsics {self}", reason="BAD_CAMERA")
        if self.fx <= 0 or self.fy <= 0 or self.depth_scale <= 0:
            raise InvalidArgumentError(
                f"fx, fy and depth_scale must be positive: {self}", reason="BAD_CAMERA"
            )

    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict[str, float | int]:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "depth_scale": self.depth_scale,
        }


def read_camera(path: str | Path) -> CameraIntrinsics:
    """Parse camera.json; InvalidArgumentError names the file and the missing or bad key."""
    path = Path(path)
    data = _read_json(path)
    if not isinstance(data, dict):
        raise _bad(path, "must hold a JSON object")
    try:
        return CameraIntrinsics(
            width=int(data["width"]),
            height=int(data["height"]),
            fx=float(data["fx"]),
            fy=float(data["fy"]),
            cx=float(data["cx"]),
            cy=float(data["cy"]),
            depth_scale=float(data.get("depth_scale", DEFAULT_DEPTH_SCALE)),
        )
    except KeyError as error:
        raise _bad(path, f"missing key {error.args[0]!r}") from None
    except (TypeError, ValueError) as error:
        raise _bad(path, f"bad value ({error})") from None
    except InvalidArgumentError as error:
        raise _bad(path, error.message) from None


def write_camera(path: str | Path, camera: CameraIntrinsics) -> None:
    Path(path).write_text(json.dumps(camera.to_dict(), indent=2) + "\n")


def read_tum_poses(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps (N,), T_world_camera (N,4,4)) from a TUM trajectory file."""
    from scipy.spatial.transform import Rotation

    path = Path(path)
    if not path.is_file():
        raise _bad(path, "missing", reason="SEQUENCE_FILE_MISSING")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            raise _bad(path, f"line {number} is not numeric") from None
        if len(values) != 8 or not np.isfinite(values).all():
            raise _bad(path, f"line {number} must hold 8 finite numbers, got {len(values)}")
        rows.append(values)
    data = np.array(rows, dtype=np.float64).reshape(-1, 8)
    quaternions = data[:, 4:8]
    norms = np.linalg.norm(quaternions, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        raise _bad(path, "quaternions must have unit norm")
    poses = np.tile(np.eye(4), (len(data), 1, 1))
    if len(data):
        poses[:, :3, :3] = Rotation.from_quat(quaternions / norms[:, None]).as_matrix()
        poses[:, :3, 3] = data[:, 1:4]
    return data[:, 0].copy(), poses


def write_tum_poses(path: str | Path, timestamps: Any, T_world_camera: Any) -> None:
    """Write T_world_camera (N,4,4) with timestamps (N,) as TUM lines."""
    from scipy.spatial.transform import Rotation

    timestamps = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    poses = np.asarray(T_world_camera, dtype=np.float64).reshape(-1, 4, 4)
    if len(timestamps) != len(poses):
        raise InvalidArgumentError(
            f"{len(timestamps)} timestamps for {len(poses)} poses", reason="BAD_POSES"
        )
    lines = []
    if len(poses):
        quaternions = Rotation.from_matrix(poses[:, :3, :3]).as_quat()  # x, y, z, w
        for t, T, q in zip(timestamps, poses, quaternions, strict=True):
            x, y, z = T[:3, 3]
            lines.append(
                f"{t:.6f} {x:.9f} {y:.9f} {z:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}"
            )
    Path(path).write_text("".join(line + "\n" for line in lines))


def read_instance_classes(path: str | Path) -> dict[int, str]:
    """instances.json as {label: class}."""
    path = Path(path)
    data = _read_json(path)
    if not isinstance(data, dict):
        raise _bad(path, "must hold a JSON object {label: {class: ...}}")
    classes = {}
    for key, value in data.items():
        if not key.isdigit() or not 0 < int(key) < 65536:
            raise _bad(path, f"label {key!r} is not an integer in 1..65535")
        if not isinstance(value, dict) or not isinstance(value.get("class"), str):
            raise _bad(path, f"label {key} needs a string 'class'")
        classes[int(key)] = value["class"]
    return classes


def write_instance_classes(path: str | Path, classes: dict[int, str]) -> None:
    data = {str(label): {"class": name} for label, name in sorted(classes.items())}
    Path(path).write_text(json.dumps(data, indent=2) + "\n")


def write_frame_images(
    folder: str | Path,
    index: int,
    color: np.ndarray,
    depth_m: np.ndarray,
    instances: np.ndarray,
    depth_scale: float = DEFAULT_DEPTH_SCALE,
) -> None:
    """Write one frame's color, depth and instance PNGs; depth 0 or non-finite = no measurement."""
    import cv2

    folder = Path(folder)
    name = frame_name(index) + ".png"
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    depth_units = np.clip(np.round(depth * depth_scale), 0, np.iinfo(np.uint16).max)
    for sub in (COLOR_DIR, DEPTH_DIR, INSTANCES_DIR):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    writes = [
        (COLOR_DIR, cv2.cvtColor(np.asarray(color, dtype=np.uint8), cv2.COLOR_RGB2BGR)),
        (DEPTH_DIR, depth_units.astype(np.uint16)),
        (INSTANCES_DIR, np.asarray(instances, dtype=np.uint16)),
    ]
    for sub, image in writes:
        if not cv2.imwrite(str(folder / sub / name), image):
            raise InvalidArgumentError(f"could not write {folder / sub / name}", reason="IO_ERROR")


@dataclass
class Frame:
    """One RGB-D frame with the segmenter's per-frame instance labels and the camera pose."""

    index: int
    timestamp: float
    color: np.ndarray  # (H,W,3) uint8 RGB
    depth_m: np.ndarray  # (H,W) float32, 0 = no measurement
    instances: np.ndarray  # (H,W) uint16, 0 = none
    T_world_camera: np.ndarray  # (4,4)


@dataclass
class GroundTruthFruit:
    """One true fruit: Sim(3) pose (rotation block = scale x R) and its world-frame mesh file."""

    id: int
    species: str
    T_world_object: np.ndarray
    scale: float
    mesh_path: Path
    centre: np.ndarray
    visible_frames: list[int] = field(default_factory=list)
    # True visible pixels in each of visible_frames (unoccluded, before the segmenter's errors).
    visible_pixels: list[int] = field(default_factory=list)

    def load_mesh(self) -> Any:
        """The true mesh in the world frame (trimesh.Trimesh)."""
        import trimesh

        return trimesh.load(self.mesh_path, force="mesh", process=False)

    def load_mesh_object_frame(self) -> Any:
        """The true mesh in the fruit's object frame (centred, +z to the peduncle)."""
        mesh = self.load_mesh()
        mesh.apply_transform(np.linalg.inv(self.T_world_object))
        return mesh


@dataclass
class GroundTruth:
    """Everything synthetic data knows that a robot would not."""

    fruits: list[GroundTruthFruit]
    # Per frame: segmenter label -> true fruit id, or None for a false-positive blob.
    frame_labels: list[dict[int, int | None]] | None
    # True camera poses when poses.txt holds noisy odometry; else None (poses.txt is exact).
    T_world_camera_true: np.ndarray | None

    def fruit(self, fruit_id: int) -> GroundTruthFruit:
        for fruit in self.fruits:
            if fruit.id == fruit_id:
                return fruit
        raise KeyError(fruit_id)


def _parse_fruit(entry: Any, path: Path, index: int) -> GroundTruthFruit:
    try:
        T = np.asarray(entry["T_world_object"], dtype=np.float64)
        mesh = Path(entry["mesh"])
        if T.shape != (4, 4):
            raise ValueError("T_world_object must be 4x4")
        mesh_path = mesh if mesh.is_absolute() else path.parent / mesh
        if not mesh_path.is_file() and (path.parent.parent / mesh).is_file():
            mesh_path = path.parent.parent / mesh  # a path relative to SEQ instead
        return GroundTruthFruit(
            id=int(entry["id"]),
            species=str(entry["species"]),
            T_world_object=T,
            scale=float(entry["scale"]),
            mesh_path=mesh_path,
            centre=np.asarray(entry.get("centre", T[:3, 3]), dtype=np.float64),
            visible_frames=[int(i) for i in entry.get("visible_frames", [])],
            visible_pixels=[int(i) for i in entry.get("visible_pixels", [])],
        )
    except KeyError as error:
        raise _bad(path, f"fruit {index} lacks key {error.args[0]!r}") from None
    except (TypeError, ValueError) as error:
        raise _bad(path, f"fruit {index}: {error}") from None


def read_groundtruth(folder: str | Path) -> GroundTruth | None:
    """Parse SEQ/groundtruth/ (mesh paths resolved); None when the folder has none."""
    gt_dir = Path(folder) / GROUNDTRUTH_DIR
    path = gt_dir / GT_FRUITS_FILE
    if not path.is_file():
        return None
    data = _read_json(path)
    if not isinstance(data, list):
        raise _bad(path, "must hold a JSON list of fruits")
    fruits = [_parse_fruit(entry, path, i) for i, entry in enumerate(data)]
    frame_labels = None
    labels_path = gt_dir / GT_FRAME_LABELS_FILE
    if labels_path.is_file():
        raw = _read_json(labels_path)
        if not isinstance(raw, list) or not all(isinstance(f, dict) for f in raw):
            raise _bad(labels_path, "must hold a list with one {label: fruit id} object per frame")
        frame_labels = [
            {int(k): (None if v is None else int(v)) for k, v in frame.items()} for frame in raw
        ]
    poses_true = None
    if (gt_dir / GT_POSES_FILE).is_file():
        poses_true = read_tum_poses(gt_dir / GT_POSES_FILE)[1]
    return GroundTruth(fruits=fruits, frame_labels=frame_labels, T_world_camera_true=poses_true)


class Sequence:
    """A sequence folder opened for reading; frames load lazily by index."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise _bad(self.folder, "not a sequence folder", reason="SEQUENCE_NOT_FOUND")
        self.camera = read_camera(self.folder / CAMERA_FILE)
        self.timestamps, self.T_world_camera = read_tum_poses(self.folder / POSES_FILE)
        self.instance_classes = read_instance_classes(self.folder / INSTANCE_CLASSES_FILE)
        for sub in (COLOR_DIR, DEPTH_DIR, INSTANCES_DIR):
            found = len(list((self.folder / sub).glob("*.png")))
            if found != len(self.timestamps):
                raise _bad(
                    self.folder / sub,
                    f"holds {found} PNGs but {POSES_FILE} has {len(self.timestamps)} poses",
                )
        self._groundtruth: GroundTruth | None = None
        self._groundtruth_read = False

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def groundtruth(self) -> GroundTruth | None:
        if not self._groundtruth_read:
            self._groundtruth = read_groundtruth(self.folder)
            self._groundtruth_read = True
        return self._groundtruth

    def _image(self, sub: str, index: int, flags: int) -> np.ndarray:
        import cv2

        path = self.folder / sub / (frame_name(index) + ".png")
        image = cv2.imread(str(path), flags)
        if image is None:
            raise _bad(path, "missing or not a readable PNG", reason="SEQUENCE_FILE_MISSING")
        if image.shape[:2] != (self.camera.height, self.camera.width):
            raise _bad(
                path,
                f"is {image.shape[1]}x{image.shape[0]}, camera.json says "
                f"{self.camera.width}x{self.camera.height}",
            )
        return image

    def __getitem__(self, index: int) -> Frame:
        import cv2

        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(f"frame {index} out of range (0..{len(self) - 1})")
        color = self._image(COLOR_DIR, index, cv2.IMREAD_COLOR)
        depth = self._image(DEPTH_DIR, index, cv2.IMREAD_UNCHANGED)
        instances = self._image(INSTANCES_DIR, index, cv2.IMREAD_UNCHANGED)
        for image, sub in ((depth, DEPTH_DIR), (instances, INSTANCES_DIR)):
            if image.dtype != np.uint16 or image.ndim != 2:
                path = self.folder / sub / (frame_name(index) + ".png")
                raise _bad(path, f"must be single-channel uint16, got {image.dtype} {image.shape}")
        return Frame(
            index=index,
            timestamp=float(self.timestamps[index]),
            color=cv2.cvtColor(color, cv2.COLOR_BGR2RGB),
            depth_m=(depth.astype(np.float32) / np.float32(self.camera.depth_scale)),
            instances=instances,
            T_world_camera=self.T_world_camera[index].copy(),
        )

    def __iter__(self):
        for index in range(len(self)):
            yield self[index]
