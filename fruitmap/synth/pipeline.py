"""`fruitmap synth` end to end: lay out a row, drive the camera past it, render, add sensor and
segmenter errors, write the sequence folder with its ground truth.

One numpy Generator seeded with `seed` is threaded through every random choice in a fixed
order, so a seed gives the same folder, byte for byte, on any run.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import fruitmap
from fruitmap.errors import InvalidArgumentError
from fruitmap.sequence import CameraIntrinsics
from fruitmap.synth import render, scene, segmenter, sensor, trajectory
from fruitmap.synth.fruits import FruitShapes
from fruitmap.synth.profiles import row_profile
from fruitmap.synth.writer import SequenceWriter

# RealSense D435 colour stream at 640x480 (depth aligned to it), a typical unit's calibration.
D435_COLOR_640x480 = CameraIntrinsics(
    width=640, height=480, fx=615.4, fy=615.7, cx=321.1, cy=238.4, depth_scale=1000.0
)
MAX_FRAMES = 100_000
MAX_FRUITS = 2_000


@dataclass(frozen=True)
class SynthConfig:
    out: Path
    species: str = "sweet_pepper"
    n_fruits: int = 30
    n_frames: int = 300
    seed: int = 0
    fruit_meshes: Path | None = None
    # Odometry drift of the reported poses, metres per metre travelled (0 = exact poses).
    pose_noise_m_per_m: float = 0.0
    overwrite: bool = False
    camera: CameraIntrinsics = D435_COLOR_640x480

    def validate(self) -> None:
        if not 1 <= self.n_frames <= MAX_FRAMES:
            raise InvalidArgumentError(f"--frames must be in 1..{MAX_FRAMES}", reason="BAD_ARG")
        if not 0 <= self.n_fruits <= MAX_FRUITS:
            raise InvalidArgumentError(f"--fruits must be in 0..{MAX_FRUITS}", reason="BAD_ARG")
        if self.seed < 0:
            raise InvalidArgumentError("--seed must be >= 0", reason="BAD_ARG")
        if not 0.0 <= self.pose_noise_m_per_m <= 0.5:
            raise InvalidArgumentError("--pose-noise must be in [0, 0.5] m/m", reason="BAD_ARG")


@dataclass
class SynthResult:
    out: Path
    n_frames: int
    n_fruits: int
    n_triangles: int
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def frames_per_second(self) -> float:
        """Frames per second of the frame loop (render, sensor, segmenter, PNG writing)."""
        loop = self.timings_s.get("frames", 0.0)
        return self.n_frames / loop if loop > 0 else float("inf")


def generate_row(
    out: Path,
    *,
    species: str = "sweet_pepper",
    fruits: int = 12,
    frames: int = 300,
    seed: int = 0,
    pose_noise_m_per_m: float = 0.0,
) -> SynthResult:
    """A 640x480 row into a new folder `out` (what benchmarks and drills map)."""
    return generate_sequence(
        SynthConfig(
            out=Path(out),
            species=species,
            n_fruits=fruits,
            n_frames=frames,
            seed=seed,
            pose_noise_m_per_m=pose_noise_m_per_m,
            overwrite=True,
        )
    )


def generate_sequence(config: SynthConfig) -> SynthResult:
    """Write one synthetic sequence folder to `config.out`."""
    config.validate()
    profile = row_profile(config.species)
    rng = np.random.default_rng(config.seed)
    camera = config.camera
    # Wall-clock seconds: scene layout, the whole frame loop, ground truth at the end; and the
    # time spent in each stage of the loop (stages overlap, so they add up to more than "frames").
    timings = dict.fromkeys(
        ("scene", "frames", "finish", "render", "sensor", "segment", "write"), 0.0
    )

    # The pass first: how far the camera drives decides how long the fruiting part of the row is.
    start = time.perf_counter()
    row_pass = trajectory.draw_pass(profile, rng)
    timestamps, T_true = trajectory.camera_path(row_pass, profile, config.n_frames, rng)
    T_reported = trajectory.add_odometry_drift(T_true, config.pose_noise_m_per_m, rng)
    half_view_m = row_pass.distance_m * 0.5 * camera.width / camera.fx
    view_x = (T_true[0, 0, 3] - 0.6 * half_view_m, T_true[-1, 0, 3] + 0.6 * half_view_m)
    shapes = FruitShapes(config.species, rng, config.fruit_meshes)
    row = scene.build_scene(profile, config.n_fruits, view_x, rng, shapes)
    renderer = render.Renderer(row, camera)
    writer = SequenceWriter(config.out, camera, overwrite=config.overwrite)
    timings["scene"] = time.perf_counter() - start

    visible: dict[int, list[tuple[int, int]]] = {}  # fruit id -> (frame, true visible pixels)
    frame_labels: list[dict[int, int | None]] = []

    def sensor_and_segmenter(index: int, frame: render.RenderedFrame) -> None:
        # Runs on one worker thread, frames in order, so the Generator is drawn in a fixed order.
        tick = time.perf_counter()
        depth = sensor.apply_depth_noise(frame.depth_m, rng, frame.cos_incidence)
        color = sensor.apply_color_noise(frame.color, rng)
        tock = time.perf_counter()
        labels, label_to_fruit = segmenter.segment(frame.fruit_ids, frame.kinds, frame.depth_m, rng)
        tick2 = time.perf_counter()
        writer.add_frame(index, color, depth, labels, frame.fruit_ids)
        ids, counts = np.unique(frame.fruit_ids[frame.fruit_ids > 0], return_counts=True)
        for fruit_id, count in zip(ids.tolist(), counts.tolist(), strict=True):
            visible.setdefault(int(fruit_id), []).append((index, int(count)))
        frame_labels.append(label_to_fruit)
        timings["sensor"] += tock - tick
        timings["segment"] += tick2 - tock
        timings["write"] += time.perf_counter() - tick2

    # Two-stage pipeline: frame i+1 renders while frame i gets its sensor and segmenter errors
    # (numpy and the ray caster release the GIL, so the two stages share the cores).
    loop_start, loop_cpu_start = time.perf_counter(), time.process_time()
    with ThreadPoolExecutor(max_workers=1) as post:
        pending: Future | None = None
        for index, T_world_camera in enumerate(T_true):
            tick = time.perf_counter()
            frame = renderer.render(T_world_camera)
            timings["render"] += time.perf_counter() - tick
            if pending is not None:
                pending.result()  # at most one frame waits: bounded memory, errors surface here
            pending = post.submit(sensor_and_segmenter, index, frame)
        if pending is not None:
            pending.result()
    writer.wait()
    timings["frames"] = time.perf_counter() - loop_start
    # CPU seconds of all threads: unlike wall time, hardly changed by other load on the machine.
    timings["frames_cpu"] = time.process_time() - loop_cpu_start
    max_label = max((label for labels in frame_labels for label in labels), default=0)

    tick = time.perf_counter()
    metadata = {
        "generator": f"fruitmap {fruitmap.__version__} synth",
        "config": {
            k: (str(v) if isinstance(v, Path) else v)
            for k, v in asdict(config).items()
            if k not in ("out", "overwrite", "camera")
        },
        "row_pass": asdict(row_pass),
        "frame_rate_hz": trajectory.FRAME_RATE_HZ,
        "depth_noise_model": asdict(sensor.D435),
        "segmenter_model": asdict(segmenter.DEFAULT_SEGMENTER),
        "n_triangles": renderer.n_triangles,
    }
    writer.finish(
        timestamps,
        T_reported,
        T_true,
        dict.fromkeys(range(1, max_label + 1), config.species),
        row.fruits,
        visible,
        frame_labels,
        metadata,
    )
    timings["finish"] = time.perf_counter() - tick
    return SynthResult(config.out, config.n_frames, len(row.fruits), renderer.n_triangles, timings)
