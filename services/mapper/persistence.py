"""Checkpoints of a session: everything its Mapper holds, in one versioned file, written
atomically, and the Mapper rebuilt from it.

DATA_DIR/<session id>/checkpoint.npz holds the session's metadata and counters (JSON), the
background volume, and per submap its volume, observation records (depth crops in millimetres,
masks as bits, cameras), lifecycle state and completion result. It is written to a temporary
file, fsynced and renamed over the previous one (then the folder fsynced), so a crash at any
moment leaves the previous checkpoint whole. A restored map is voxel for voxel the one saved:
fed the frames after the checkpoint, it ends where an uninterrupted run ends.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from fruitmap.completer.pose_spread import PoseSpread, pose_spread_json
from fruitmap.completer.types import CompletionResult, CompletionStatus, ViewObservation
from fruitmap.errors import FailedPreconditionError
from fruitmap.geometry.fruit_size import FruitSize, fruit_size, size_json
from fruitmap.mapper.map.fruit_submap import FruitStatus, FruitSubmap
from fruitmap.mapper.map.observations import ObservationRecord
from fruitmap.mapper.map.tsdf_volume import TsdfVolume

FORMAT_VERSION = 1
CHECKPOINT_FILE = "checkpoint.npz"
# Crops travel as sensor units, as on the wire: float32 metres from millimetres come back exact.
DEPTH_UNITS_PER_M = 1000.0


def _volume_arrays(prefix: str, volume: TsdfVolume, arrays: dict) -> None:
    for key, value in volume.to_arrays().items():
        arrays[f"{prefix}/{key}"] = value


def _volume_from(prefix: str, arrays) -> TsdfVolume:
    start = prefix + "/"
    return TsdfVolume.from_arrays(
        {key[len(start) :]: arrays[key] for key in arrays.files if key.startswith(start)}
    )


def _result_meta(result: CompletionResult) -> dict:
    return {
        "species": result.species,
        "T_world_object": np.asarray(result.T_world_object).tolist(),
        "scale": result.scale,
        "latent": np.asarray(result.latent).tolist(),
        "status": result.status.value,
        "status_message": result.status_message,
        "iterations": result.iterations,
        "converged": result.converged,
        "term_costs": result.term_costs,
        "cost_history": list(result.cost_history),
        "timings": result.timings,
        "observed_fraction": result.observed_fraction,
        "contradicted_fraction": result.contradicted_fraction,
        "points_contradicted_fraction": result.points_contradicted_fraction,
        "size": size_json(result.size),
        "pose_spread": pose_spread_json(result.pose_spread),
    }


def _result_from(meta: dict, vertices: np.ndarray, faces: np.ndarray) -> CompletionResult:
    return CompletionResult(
        species=meta["species"],
        T_world_object=np.asarray(meta["T_world_object"], dtype=np.float64),
        scale=float(meta["scale"]),
        latent=np.asarray(meta["latent"], dtype=np.float64),
        vertices_world=vertices,
        faces=faces,
        status=CompletionStatus(meta["status"]),
        status_message=meta["status_message"],
        iterations=int(meta["iterations"]),
        converged=bool(meta["converged"]),
        term_costs=dict(meta["term_costs"]),
        cost_history=list(meta["cost_history"]),
        timings=dict(meta["timings"]),
        observed_fraction=float(meta["observed_fraction"]),
        contradicted_fraction=float(meta["contradicted_fraction"]),
        points_contradicted_fraction=float(meta["points_contradicted_fraction"]),
        # Checkpoints written before sizes existed have none: measured again from the mesh.
        size=FruitSize.from_json(meta["size"])
        if meta.get("size") is not None
        else _measured_size(meta, vertices, faces),
        # None for a single fit, and in checkpoints written before the spread existed.
        pose_spread=PoseSpread.from_json(meta["pose_spread"])
        if meta.get("pose_spread") is not None
        else None,
    )


def _measured_size(meta: dict, vertices: np.ndarray, faces: np.ndarray) -> FruitSize | None:
    if not len(faces):
        return None
    T_world_object = np.asarray(meta["T_world_object"], dtype=np.float64)
    return fruit_size(vertices, faces, T_world_object)


def snapshot(mapper, session_meta: dict) -> dict[str, np.ndarray]:
    """The arrays of a checkpoint of `mapper` (call under the mapper's lock)."""
    panoptic = mapper.map
    arrays: dict[str, np.ndarray] = {}
    _volume_arrays("background", panoptic.background, arrays)
    submaps = []
    for submap in panoptic.submaps.values():
        key = f"s{submap.submap_id}"
        _volume_arrays(f"{key}/volume", submap.volume, arrays)
        records = []
        for i, record in enumerate(submap.observations):
            view = record.view
            units = np.round(view.depth_m * DEPTH_UNITS_PER_M).clip(0, 65535).astype(np.uint16)
            arrays[f"{key}/obs{i}/depth"] = units
            arrays[f"{key}/obs{i}/mask"] = np.packbits(view.mask)
            records.append(
                {
                    "frame_index": record.frame_index,
                    "mask_pixels": record.mask_pixels,
                    "touches_border": record.touches_border,
                    "K": view.K.tolist(),
                    "T_world_camera": view.T_world_camera.tolist(),
                    "shape": list(view.mask.shape),
                }
            )
        result = None
        if submap.result is not None:
            result = _result_meta(submap.result)
            arrays[f"{key}/result/vertices"] = np.asarray(submap.result.vertices_world)
            arrays[f"{key}/result/faces"] = np.asarray(submap.result.faces)
        submaps.append(
            {
                "submap_id": submap.submap_id,
                "species": submap.species,
                "fruit_id": submap.fruit_id,
                "status": submap.status.value,
                "status_message": submap.status_message,
                "first_seen": submap.first_seen,
                "last_seen": submap.last_seen,
                "sightings": submap.sightings,
                "associations": [list(pair) for pair in submap.associations],
                "generation": submap.generation,
                "result_generation": submap.result_generation,
                "groundtruth_id": submap.groundtruth_id,
                "observations": records,
                "result": result,
            }
        )
    meta = {
        "format_version": FORMAT_VERSION,
        "session": session_meta,
        "settings": mapper.settings.model_dump(),
        "frames_integrated": mapper.frames_integrated,
        "last_frame_index": mapper.last_frame_index,
        "next_submap_id": panoptic._next_submap_id,
        "next_fruit_id": panoptic._next_fruit_id,
        "discarded_candidates": panoptic.discarded_candidates,
        "submaps": submaps,
    }
    arrays["meta"] = np.array(json.dumps(meta))
    return arrays


def write_atomically(folder: Path, arrays: dict[str, np.ndarray]) -> Path:
    """Writes DATA/<session>/checkpoint.npz so that a crash leaves the previous one valid."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / CHECKPOINT_FILE
    temporary = folder / (CHECKPOINT_FILE + ".tmp")
    with open(temporary, "wb") as handle:
        np.savez(handle, **arrays)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)
    directory = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(directory)  # the rename itself survives a power cut
    finally:
        os.close(directory)
    return path


def read(path: Path) -> tuple[dict, np.lib.npyio.NpzFile]:
    """(meta, arrays) of a checkpoint; FailedPreconditionError if it is not one we can read."""
    try:
        arrays = np.load(path, allow_pickle=False)
        meta = json.loads(str(arrays["meta"]))
    except (OSError, ValueError, KeyError) as error:
        raise FailedPreconditionError(
            f"{path}: not a readable checkpoint ({error})", reason="BAD_CHECKPOINT"
        ) from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise FailedPreconditionError(
            f"{path}: checkpoint format {meta.get('format_version')}, this mapper reads "
            f"{FORMAT_VERSION}",
            reason="BAD_CHECKPOINT",
        )
    return meta, arrays


def restore_into(mapper, meta: dict, arrays) -> None:
    """Puts a checkpoint's map into a new Mapper made with the checkpoint's settings."""
    panoptic = mapper.map
    panoptic.background = _volume_from("background", arrays)
    panoptic.submaps.clear()
    panoptic._by_fruit_id.clear()
    for entry in meta["submaps"]:
        key = f"s{entry['submap_id']}"
        submap = FruitSubmap(
            entry["submap_id"],
            entry["species"],
            _volume_from(f"{key}/volume", arrays),
            first_seen=entry["first_seen"],
            max_observations=mapper.settings.max_observations,
            groundtruth_id=entry["groundtruth_id"],
        )
        submap.fruit_id = entry["fruit_id"]
        submap.status = FruitStatus(entry["status"])
        submap.status_message = entry["status_message"]
        submap.last_seen = entry["last_seen"]
        submap.sightings = entry["sightings"]
        submap.associations = [tuple(pair) for pair in entry["associations"]]
        submap.generation = entry["generation"]
        submap.result_generation = entry["result_generation"]
        for i, record in enumerate(entry["observations"]):
            shape = tuple(record["shape"])
            mask = np.unpackbits(arrays[f"{key}/obs{i}/mask"])[: shape[0] * shape[1]]
            depth = arrays[f"{key}/obs{i}/depth"].astype(np.float32) / np.float32(DEPTH_UNITS_PER_M)
            view = ViewObservation(
                np.asarray(record["K"], dtype=np.float64),
                np.asarray(record["T_world_camera"], dtype=np.float64),
                depth,
                mask.reshape(shape).astype(bool),
            )
            submap.observations.append(
                ObservationRecord(
                    record["frame_index"], view, record["mask_pixels"], record["touches_border"]
                )
            )
        if entry["result"] is not None:
            submap.result = _result_from(
                entry["result"],
                arrays[f"{key}/result/vertices"],
                arrays[f"{key}/result/faces"],
            )
        panoptic.submaps[submap.submap_id] = submap
        if submap.fruit_id is not None:
            panoptic._by_fruit_id[submap.fruit_id] = submap
    panoptic._next_submap_id = meta["next_submap_id"]
    panoptic._next_fruit_id = meta["next_fruit_id"]
    panoptic.discarded_candidates = meta["discarded_candidates"]
    mapper.frames_integrated = meta["frames_integrated"]
    mapper.last_frame_index = meta["last_frame_index"]
