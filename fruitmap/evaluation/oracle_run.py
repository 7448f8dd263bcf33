"""Every true fruit of a synthetic row completed from its oracle observations, no map at all.

The reference that `fruitmap eval` puts beside the mapper: each fruit's points are the
back-projected mask pixels of every frame that saw it, gathered through the ground truth's
labels and averaged per 3 mm voxel (fruitmap.evaluation.oracle_observations), and its views
the frames with its largest masks. Writes a `fruitmap run` result folder (fruits.json and
meshes/), so the same scoring applies.
"""

from __future__ import annotations

import time
from pathlib import Path

from fruitmap.completer.pose_spread import pose_spread_json
from fruitmap.completer.types import CompletionInput
from fruitmap.errors import FruitmapError
from fruitmap.evaluation.oracle_observations import fruit_views, gather_points
from fruitmap.geometry.fruit_size import size_json
from fruitmap.run_results import FruitRecord, write_run_results

MIN_POINTS = 50  # fewer oracle points than this: the fruit is not completed


def run_oracle(dataset: str | Path, out_dir: str | Path, completer) -> dict:
    """Completes every true fruit; returns {"wall_s", "completion_s": [...], "fruits"}."""
    from fruitmap.sequence import Sequence

    start = time.perf_counter()
    observations = gather_points(dataset)
    records, seconds = [], []
    for truth in Sequence(dataset).groundtruth.fruits:
        seen = observations.get(truth.id)
        frames = 0 if seen is None else len(seen.frames)
        if seen is None or len(seen.points_world) < MIN_POINTS:
            records.append(
                FruitRecord(truth.id, truth.species, "insufficient_observations", frames)
            )
            continue
        inp = CompletionInput(truth.species, seen.points_world, fruit_views(dataset, truth.id))
        try:
            result = completer.complete(inp)
        except FruitmapError as error:
            extra = {"status_message": f"{error.reason}: {error.message}"}
            records.append(FruitRecord(truth.id, truth.species, "failed", frames, extra=extra))
            continue
        seconds.append(result.timings["total_s"])
        records.append(
            FruitRecord(
                truth.id,
                truth.species,
                "implausible" if result.status.value == "implausible" else "completed",
                frames,
                result.T_world_object,
                result.scale,
                result.vertices_world,
                result.faces,
                extra={
                    "status_message": result.status_message,
                    "observed_fraction": result.observed_fraction,
                    "contradicted_fraction": result.contradicted_fraction,
                    "size": size_json(result.size),
                    "pose_spread": pose_spread_json(result.pose_spread),
                },
            )
        )
    write_run_results(out_dir, records)
    return {"wall_s": time.perf_counter() - start, "completion_s": seconds, "fruits": len(records)}
