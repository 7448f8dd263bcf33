"""The mapper's ingest speed: frames per second of decode + integrate + track, per step.

A 640x480 synthetic row (default 300 frames, 12 fruits) is mapped `repeats` times with no
completer (completion is not ingest). Per run: wall frames per second of the whole loop
(decoding the PNGs of the sequence folder included, on a thread one frame ahead, as `fruitmap
run` does: decode then overlaps the integration), the time of each step per frame, and what
the map holds at the end (memory of the fruit submaps and of the background per metre of row).
In the same run, the floor: Open3D's own VoxelBlockGrid integrating the same depth frames at
1 cm (decoded beforehand; the block lookup and integrate calls only). With `grpc`, also through
a real mapper server in its own process (`fruitmap serve mapper --completer none`): one robot
streaming the sequence folder's PNGs as they are, and `robots` robots streaming it at once into
their own sessions (frames per second of each, until its last acknowledgement).
"""

from __future__ import annotations

import os
import statistics
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from fruitmap.mapper.pipeline import STEPS


@dataclass
class IngestRun:
    fps: float
    cpu_ms_per_frame: float  # this process, all its threads
    step_ms: dict[str, float]
    fruits: int
    fruit_submap_mb: float  # mean memory of one fruit submap
    background_mb_per_m: float
    row_length_m: float


@dataclass
class MapperBenchmarkResult:
    dataset: str
    frames: int
    image: str
    runs: list[IngestRun] = field(default_factory=list)
    open3d_floor_fps: list[float] = field(default_factory=list)
    grpc_fps: list[float] = field(default_factory=list)  # one robot through a server
    # CPU per frame of that run: the server process, and the robot client (this process)
    grpc_server_cpu_ms: list[float] = field(default_factory=list)
    grpc_client_cpu_ms: list[float] = field(default_factory=list)
    robots: int = 0
    robots_fps: list[list[float]] = field(default_factory=list)  # per run, per robot
    # The mapper on CPU 0 alone (embedded, or the server with the robot client on CPU 1)
    pinned_embedded_fps: list[float] = field(default_factory=list)
    pinned_grpc_fps: list[float] = field(default_factory=list)

    @property
    def median_fps(self) -> float:
        return statistics.median(run.fps for run in self.runs)

    @property
    def median_floor_fps(self) -> float:
        return statistics.median(self.open3d_floor_fps)

    def median_step_ms(self) -> dict[str, float]:
        return {s: statistics.median(run.step_ms[s] for run in self.runs) for s in STEPS}

    def to_dict(self) -> dict:
        extra = {}
        if self.grpc_fps:
            extra = {
                "median_grpc_fps": statistics.median(self.grpc_fps),
                "grpc_slower_percent": 100.0
                * (1 - statistics.median(self.grpc_fps) / self.median_fps),
                "median_robot_fps": statistics.median(f for run in self.robots_fps for f in run),
                "median_grpc_server_cpu_ms": statistics.median(self.grpc_server_cpu_ms),
                "median_grpc_client_cpu_ms": statistics.median(self.grpc_client_cpu_ms),
            }
        if self.pinned_grpc_fps:
            pinned_embedded = statistics.median(self.pinned_embedded_fps)
            pinned_grpc = statistics.median(self.pinned_grpc_fps)
            extra |= {
                "median_pinned_embedded_fps": pinned_embedded,
                "median_pinned_grpc_fps": pinned_grpc,
                "pinned_grpc_slower_percent": 100.0 * (1 - pinned_grpc / pinned_embedded),
            }
        return (
            asdict(self)
            | extra
            | {
                "median_fps": self.median_fps,
                "median_open3d_floor_fps": self.median_floor_fps,
                "median_step_ms": self.median_step_ms(),
            }
        )


class MapperBenchmark:
    def __init__(
        self,
        dataset: str | Path,
        *,
        repeats: int = 3,
        settings=None,
        grpc: bool = False,
        robots: int = 4,
    ):
        self.dataset = Path(dataset)
        self.repeats = repeats
        self.settings = settings
        self.grpc = grpc
        self.robots = robots

    def run(self) -> MapperBenchmarkResult:
        from fruitmap.sequence import Sequence

        sequence = Sequence(self.dataset)
        camera = sequence.camera
        result = MapperBenchmarkResult(
            str(self.dataset), len(sequence), f"{camera.width}x{camera.height}"
        )
        server = pinned_server = None
        if self.grpc:
            from fruitmap.rpc.local_server import LocalServer

            server = LocalServer("mapper", ["--completer", "none"]).start()
            result.robots = self.robots
            if _can_pin():
                pinned_server = LocalServer("mapper", ["--completer", "none"], cpus={MAPPER_CPU})
                pinned_server.start()
        try:
            for repeat in range(self.repeats):
                result.runs.append(self._ingest(sequence))
                result.open3d_floor_fps.append(self._open3d_floor(sequence))
                if server is not None:
                    server_cpu, client_cpu = server.cpu_s(), _process_cpu_s()
                    result.grpc_fps += self._streamed(server.address, [f"r{repeat}"])
                    frames = result.frames
                    result.grpc_server_cpu_ms.append(1e3 * (server.cpu_s() - server_cpu) / frames)
                    result.grpc_client_cpu_ms.append(1e3 * (_process_cpu_s() - client_cpu) / frames)
                    sessions = [f"r{repeat}-{k}" for k in range(self.robots)]
                    result.robots_fps.append(self._streamed(server.address, sessions))
                if pinned_server is not None:
                    self._pinned(result, pinned_server.address, f"pinned-{repeat}")
        finally:
            for each in (server, pinned_server):
                if each is not None:
                    each.stop()
        return result

    def _pinned(self, result: MapperBenchmarkResult, address: str, session_id: str) -> None:
        """The embedded mapper alone on MAPPER_CPU, then the pinned server there with the
        robot client on CLIENT_CPU (fruitmap.evaluation.pinned_ingest)."""
        from fruitmap.evaluation.pinned_ingest import run_pinned

        dataset = str(self.dataset)
        embedded = run_pinned({MAPPER_CPU}, "embedded", dataset)
        streamed = run_pinned({CLIENT_CPU}, "stream", dataset, address, session_id)
        result.pinned_embedded_fps.append(embedded["fps"])
        result.pinned_grpc_fps.append(streamed["fps"])

    def _streamed(self, address: str, session_ids: list[str]) -> list[float]:
        """Frames per second of each session, all streaming the sequence at once."""
        import threading

        from fruitmap.clients.mapper_client import MapperClient, sequence_frames
        from fruitmap.rpc.arrays import intrinsics_to_proto
        from fruitmap.sequence import Sequence

        camera = Sequence(self.dataset).camera
        frames = sequence_frames(self.dataset, requests=True)
        fps: dict[str, float] = {}

        def robot(session_id: str) -> None:
            with MapperClient(address) as client:
                client.create_session(
                    session_id=session_id,
                    intrinsics=intrinsics_to_proto(camera.K, camera.width, camera.height),
                    depth_scale=camera.depth_scale,
                )
                start = time.perf_counter()
                summary = client.stream_frames(session_id, frames)
                fps[session_id] = summary.integrated / (time.perf_counter() - start)
                client.close_session(session_id, wait_for_completion=False)

        threads = [threading.Thread(target=robot, args=(s,)) for s in session_ids]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        return [fps[s] for s in session_ids]

    def _ingest(self, sequence) -> IngestRun:
        from fruitmap.mapper.mapper import Mapper
        from fruitmap.mapper.pipeline import read_frames

        mapper = Mapper(self.settings)
        steps = dict.fromkeys(STEPS, 0.0)
        cpu = _process_cpu_s()
        start = time.perf_counter()
        for frame, decode_s in read_frames(sequence):
            steps["decode"] += decode_s
            report = mapper.integrate(frame)
            for step in STEPS[1:]:
                steps[step] += report.timings_s[step]
        elapsed = time.perf_counter() - start
        cpu = _process_cpu_s() - cpu
        fruits = mapper.fruits()
        row_length = float(np.ptp(sequence.T_world_camera[:, 0, 3])) or 1.0
        memory = [s.volume.memory_bytes() for s in fruits]
        return IngestRun(
            fps=len(sequence) / elapsed,
            cpu_ms_per_frame=1e3 * cpu / len(sequence),
            step_ms={k: 1000.0 * v / len(sequence) for k, v in steps.items()},
            fruits=len(fruits),
            fruit_submap_mb=float(np.mean(memory)) / 1e6 if memory else 0.0,
            background_mb_per_m=mapper.map.background.memory_bytes() / 1e6 / row_length,
            row_length_m=row_length,
        )

    def _open3d_floor(self, sequence) -> float:
        import open3d as o3d
        import open3d.core as o3c

        K = o3c.Tensor(sequence.camera.K, o3c.float64)
        depths, extrinsics = [], []
        for index in range(len(sequence)):
            frame = sequence[index]
            depths.append(o3d.t.geometry.Image(o3c.Tensor(frame.depth_m)))
            extrinsics.append(o3c.Tensor(np.linalg.inv(frame.T_world_camera), o3c.float64))
        grid = o3d.t.geometry.VoxelBlockGrid(
            ["tsdf", "weight"], [o3c.float32, o3c.float32], [[1], [1]],
            voxel_size=0.01, block_resolution=8, block_count=20_000,
        )  # fmt: skip
        start = time.perf_counter()
        for depth, extrinsic in zip(depths, extrinsics, strict=True):
            blocks = grid.compute_unique_block_coordinates(depth, K, extrinsic, 1.0, 1.3, 3.0)
            grid.integrate(blocks, depth, K, extrinsic, 1.0, 1.3, 3.0)
        return len(depths) / (time.perf_counter() - start)


MAPPER_CPU, CLIENT_CPU = 0, 1


def _can_pin() -> bool:
    return hasattr(os, "sched_setaffinity") and {MAPPER_CPU, CLIENT_CPU} <= os.sched_getaffinity(0)


def _process_cpu_s() -> float:
    return time.process_time()  # all threads of this process, at the clock's resolution


def markdown(result: MapperBenchmarkResult) -> str:
    """The benchmark's table (docs/benchmarks.md keeps the current one)."""
    steps = result.median_step_ms()
    runs = result.runs
    lines = [
        f"{result.frames} frames {result.image}, {runs[0].fruits} map fruits, "
        f"{len(runs)} runs (medians)",
        "",
        "| ingest fps | Open3D floor fps (1 cm, depth only) | "
        + " | ".join(f"{s} ms" for s in STEPS)
        + " | fruit submap MB | background MB per m |",
        "|---" * (4 + len(STEPS)) + "|",
        f"| {result.median_fps:.1f} | {result.median_floor_fps:.1f} | "
        + " | ".join(f"{steps[s]:.2f}" for s in STEPS)
        + f" | {statistics.median(r.fruit_submap_mb for r in runs):.2f} | "
        f"{statistics.median(r.background_mb_per_m for r in runs):.1f} |",
    ]
    if result.grpc_fps:
        document = result.to_dict()
        per_robot = [f for run in result.robots_fps for f in run]
        lines += [
            "",
            f"| embedded fps | one robot through a mapper server, fps | slower | "
            f"{result.robots} robots at once: fps per robot (median, min-max) |",
            "|---|---|---|---|",
            f"| {result.median_fps:.1f} | {document['median_grpc_fps']:.1f} | "
            f"{document['grpc_slower_percent']:.1f} % | {statistics.median(per_robot):.1f} "
            f"({min(per_robot):.1f}-{max(per_robot):.1f}) |",
            "",
            "| CPU ms per frame: embedded (all threads) | mapper server process | robot client |",
            "|---|---|---|",
            f"| {statistics.median(r.cpu_ms_per_frame for r in runs):.1f} | "
            f"{document['median_grpc_server_cpu_ms']:.1f} | "
            f"{document['median_grpc_client_cpu_ms']:.1f} |",
        ]
    if result.pinned_grpc_fps:
        document = result.to_dict()
        lines += [
            "",
            "| mapper alone on CPU 0: embedded fps | server on CPU 0, robot client on CPU 1, fps "
            "| slower |",
            "|---|---|---|",
            f"| {document['median_pinned_embedded_fps']:.1f} | "
            f"{document['median_pinned_grpc_fps']:.1f} | "
            f"{document['pinned_grpc_slower_percent']:.1f} % |",
        ]
    return "\n".join(lines) + "\n"
