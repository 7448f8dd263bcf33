"""`fruitmap run` embedded: a sequence folder through a Mapper, and the run's result folder.

Writes (design brief Sec. 2) DIR/fruits.json, DIR/meshes/<id>.ply (world frame) and
DIR/background.ply (the background's coloured mesh), and beside them DIR/observations/<id>.ply
(each fruit's submap surface: what `fruitmap complete --points` takes), DIR/tracking.json
(which frame's label went into which fruit: what `fruitmap eval` scores tracking with) and
DIR/run.json (settings, counts, timings).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fruitmap.completer.pose_spread import pose_spread_json
from fruitmap.geometry.fruit_size import size_json
from fruitmap.mapper.frame import frame_from_sequence
from fruitmap.mapper.map.fruit_submap import FruitSubmap
from fruitmap.mapper.mapper import Mapper, make_tracker
from fruitmap.mapper.settings import MapSettings
from fruitmap.run_results import FruitRecord, write_run_results

BACKGROUND_FILE = "background.ply"
TRACKING_FILE = "tracking.json"
RUN_FILE = "run.json"
OBSERVATIONS_DIR = "observations"
STEPS = ("decode", "validate", "tracking", "background", "fruits", "lifecycle")


@dataclass
class RunSummary:
    out: Path
    frames: int
    fruits: int
    statuses: dict[str, int]
    discarded_candidates: int
    ingest_s: float  # decode + integrate of every frame
    wall_s: float  # the whole run, completions included
    step_s: dict[str, float] = field(default_factory=dict)  # summed over frames

    @property
    def ingest_fps(self) -> float:
        return self.frames / self.ingest_s if self.ingest_s > 0 else float("inf")


def fruit_record(submap: FruitSubmap) -> FruitRecord:
    """One fruits.json entry (run_results.FruitRecord) of a map fruit."""
    result = submap.result
    centre = submap.centre()
    extra = {
        "status_message": submap.status_message,
        "submap_points": len(submap.surface()),
        "centre_observed": None if centre is None else [float(c) for c in centre],
    }
    if result is None:
        return FruitRecord(submap.fruit_id, submap.species, submap.status.value, submap.sightings,
                           extra=extra)  # fmt: skip
    extra |= {
        "latent": [float(x) for x in result.latent],
        "iterations": result.iterations,
        "converged": result.converged,
        "time_s": result.timings.get("total_s"),
        "observed_fraction": result.observed_fraction,
        "contradicted_fraction": result.contradicted_fraction,
        "points_contradicted_fraction": result.points_contradicted_fraction,
        "size": size_json(result.size),  # docs/completer.md, "Fruit size"
        "pose_spread": pose_spread_json(result.pose_spread),  # docs/completer.md, "Pose spread"
    }
    return FruitRecord(
        submap.fruit_id,
        submap.species,
        submap.status.value,
        submap.sightings,
        result.T_world_object,
        result.scale,
        result.vertices_world,
        result.faces,
        extra=extra,
    )


def write_map(mapper: Mapper, out_dir: str | Path, run_info: dict | None = None) -> Path:
    """The run's result folder from a mapper's current state; returns fruits.json's path."""
    import trimesh

    out = Path(out_dir)
    fruits = mapper.fruits()
    path = write_run_results(out, [fruit_record(s) for s in fruits])
    (out / OBSERVATIONS_DIR).mkdir(parents=True, exist_ok=True)
    for submap in fruits:
        surface = submap.surface()
        if len(surface):
            trimesh.PointCloud(surface).export(out / OBSERVATIONS_DIR / f"{submap.fruit_id}.ply")
    vertices, faces, colors = mapper.map.background.mesh()
    background = trimesh.Trimesh(vertices, faces, vertex_colors=colors, process=False)
    background.export(out / BACKGROUND_FILE)
    tracking = {
        "fruits": {str(s.fruit_id): [list(pair) for pair in s.associations] for s in fruits},
        "discarded_candidates": mapper.map.discarded_candidates,
    }
    (out / TRACKING_FILE).write_text(json.dumps(tracking))
    if run_info is not None:
        (out / RUN_FILE).write_text(json.dumps(run_info, indent=2))
    return path


def read_frames(sequence, *, threads: int | None = None):
    """(frame, decode seconds) of every frame, decoded ahead on `threads` threads (default
    fruitmap.mapper.decode_ahead.DECODE_THREADS): PNG decoding overlaps integration."""
    from fruitmap.mapper.decode_ahead import DECODE_THREADS, decoded_in_order

    def decode(index: int):
        tick = time.perf_counter()
        frame = frame_from_sequence(sequence, index)
        return frame, time.perf_counter() - tick

    yield from decoded_in_order(range(len(sequence)), decode, threads=threads or DECODE_THREADS)


def run_sequence(
    folder: str | Path,
    out_dir: str | Path,
    *,
    settings: MapSettings | None = None,
    completer=None,
    completion_workers: int = 1,
    perfect_tracking: bool = False,
    progress: bool = False,
    completion_timeout_s: float | None = None,
    species=None,
) -> RunSummary:
    """Maps every frame of sequence `folder`, completes every fruit, writes `out_dir`.

    `completer` None leaves the fruits frozen (ingest only). `perfect_tracking` associates
    through the ground truth's labels (synthetic data; the evaluations' reference). `species`
    (a fruitmap.mapper.species_table.SpeciesTable) the species the mapper knows; default the
    shipped ones.
    """
    from fruitmap.sequence import Sequence

    sequence = Sequence(folder)
    settings = settings or MapSettings()
    tracker = None
    if perfect_tracking:
        groundtruth = sequence.groundtruth
        if groundtruth is None or groundtruth.frame_labels is None:
            from fruitmap.errors import NotFoundError

            raise NotFoundError(
                f"{folder}: perfect tracking needs groundtruth/frame_labels.json",
                reason="NO_GROUNDTRUTH",
            )
        tracker = make_tracker(settings, groundtruth.frame_labels)
    mapper = Mapper(
        settings,
        completer=completer,
        tracker=tracker,
        completion_workers=completion_workers,
        species=species,
    )
    steps = dict.fromkeys(STEPS, 0.0)
    start = time.perf_counter()
    frames = read_frames(sequence)
    if progress:
        from tqdm import tqdm

        frames = tqdm(frames, total=len(sequence), desc="mapping", unit="frame")
    try:
        for frame, decode_s in frames:
            steps["decode"] += decode_s
            report = mapper.integrate(frame)
            for step in STEPS[1:]:
                steps[step] += report.timings_s[step]
        ingest_s = time.perf_counter() - start
        mapper.close(wait=completer is not None, timeout_s=completion_timeout_s)
    finally:
        mapper.shutdown()
    wall_s = time.perf_counter() - start
    fruits = mapper.fruits()
    statuses: dict[str, int] = {}
    for submap in fruits:
        statuses[submap.status.value] = statuses.get(submap.status.value, 0) + 1
    summary = RunSummary(
        Path(out_dir),
        len(sequence),
        len(fruits),
        statuses,
        mapper.map.discarded_candidates,
        ingest_s,
        wall_s,
        steps,
    )
    run_info = {
        "dataset": str(folder),
        "settings": settings.model_dump(),
        "perfect_tracking": perfect_tracking,
        "frames": summary.frames,
        "fruits": summary.fruits,
        "statuses": statuses,
        "discarded_candidates": summary.discarded_candidates,
        "ingest_s": ingest_s,
        "ingest_fps": summary.ingest_fps,
        "wall_s": wall_s,
        "step_ms_per_frame": {k: 1000.0 * v / max(1, summary.frames) for k, v in steps.items()},
        "completion_s": [s.result.timings.get("total_s") for s in fruits if s.result is not None],
        "median_completion_s": (
            float(np.median([s.result.timings["total_s"] for s in fruits if s.result]))
            if any(s.result for s in fruits)
            else None
        ),
    }
    write_map(mapper, out_dir, run_info)
    return summary
