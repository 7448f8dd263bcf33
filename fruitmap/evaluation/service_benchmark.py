"""A row end to end through real servers on loopback, against the same row embedded.

Embedded: `fruitmap run`'s pipeline in this process (one torch thread, as a worker runs).
Served: a mapper server and 1 or 2 completer workers, each in its own process; the row is
streamed (its PNGs as they are), the session closed with every fruit completed, and the export
unpacked (what `fruitmap run --mapper` does). Reported: whether the fruits are the same (ids,
statuses, detections), the largest chamfer between a served fruit's mesh and the embedded one's,
and the wall time of each (streaming to the last completion).
"""

from __future__ import annotations

import io
import json
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np


def _embedded(dataset, out: Path) -> float:
    import torch

    from fruitmap.mapper.completers import InProcessCompleter
    from fruitmap.mapper.pipeline import run_sequence

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    completer = InProcessCompleter()
    try:
        start = time.perf_counter()
        run_sequence(dataset, out, completer=completer, completion_workers=2)
        return time.perf_counter() - start
    finally:
        torch.set_num_threads(threads)


def _served(dataset, out: Path, workers: int) -> float:
    from fruitmap.cli.stream import stream_sequence
    from fruitmap.clients.mapper_client import MapperClient
    from fruitmap.rpc.local_server import LocalServer

    completers = [LocalServer("completer").start() for _ in range(workers)]
    args = [a for c in completers for a in ("--completer", c.address)]
    mapper = LocalServer("mapper", [*args, "--completion-workers", str(2 * workers)]).start()
    try:
        start = time.perf_counter()
        session_id, _, _ = stream_sequence(dataset, mapper.address, close=True, progress=False)
        seconds = time.perf_counter() - start
        with MapperClient(mapper.address) as client:
            archive = client.export_map(session_id)
        zipfile.ZipFile(io.BytesIO(archive)).extractall(out)
        return seconds
    finally:
        mapper.stop()
        for completer in completers:
            completer.stop()


def _compare(served: Path, embedded: Path) -> dict:
    import trimesh

    from fruitmap.evaluation.metrics import chamfer_distance_mm

    a = json.loads((served / "fruits.json").read_text())
    b = json.loads((embedded / "fruits.json").read_text())
    same = [(f["id"], f["status"], f["observations"]) for f in a] == [
        (f["id"], f["status"], f["observations"]) for f in b
    ]
    tracking_same = (
        json.loads((served / "tracking.json").read_text())["fruits"]
        == json.loads((embedded / "tracking.json").read_text())["fruits"]
    )
    chamfers = []
    for fa, fb in zip(a, b, strict=False):
        if fa["mesh"] and fb["mesh"]:
            ma = trimesh.load(served / fa["mesh"], force="mesh")
            mb = trimesh.load(embedded / fb["mesh"], force="mesh")
            chamfers.append(chamfer_distance_mm(ma.sample(5000, seed=0), mb.sample(5000, seed=0)))
    return {
        "fruits": len(a),
        "same_fruits_and_statuses": same,
        "same_detections": tracking_same,
        "max_mesh_chamfer_mm": float(np.max(chamfers)) if chamfers else None,
        "median_mesh_chamfer_mm": float(np.median(chamfers)) if chamfers else None,
    }


def run(dataset) -> dict:
    with tempfile.TemporaryDirectory(prefix="fruitmap-bench-service-") as tmp:
        tmp = Path(tmp)
        result = {"embedded_s": _embedded(dataset, tmp / "embedded")}
        for workers in (1, 2):
            result[f"served_{workers}_workers_s"] = _served(dataset, tmp / f"w{workers}", workers)
            result[f"served_{workers}_workers"] = _compare(tmp / f"w{workers}", tmp / "embedded")
    return result
