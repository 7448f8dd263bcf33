"""The result folder of `fruitmap run` (design brief, Sec. 2): fruits.json and meshes/<id>.ply.

fruits.json is a list with, per fruit: id, species, T_world_object (4x4 row-major Sim(3),
rotation block = scale x R), scale, mesh (path relative to the folder), status, observations;
we add latent, iterations, converged, time_s, status_message, the observed and contradicted
fractions (`fruitmap demo`) and `size` (height, equatorial diameter, volume, mass:
docs/completer.md, "Fruit size"). Meshes are in the world frame.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fruitmap.errors import InvalidArgumentError

FRUITS_FILE = "fruits.json"
MESHES_DIR = "meshes"


@dataclass
class FruitRecord:
    """One fruit of the inventory, as written to fruits.json."""

    id: int
    species: str
    status: str
    observations: int
    T_world_object: np.ndarray | None = None
    scale: float | None = None
    vertices_world: np.ndarray | None = None
    faces: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def write_run_results(out_dir: str | Path, fruits: list[FruitRecord]) -> Path:
    """Writes fruits.json and one world-frame PLY per completed fruit; returns fruits.json."""
    import trimesh

    out = Path(out_dir)
    (out / MESHES_DIR).mkdir(parents=True, exist_ok=True)
    entries = []
    for fruit in fruits:
        entry = {
            "id": int(fruit.id),
            "species": fruit.species,
            "T_world_object": None,
            "scale": None,
            "mesh": None,
            "status": fruit.status,
            "observations": int(fruit.observations),
            **fruit.extra,
        }
        if fruit.T_world_object is not None:
            entry["T_world_object"] = np.asarray(fruit.T_world_object).tolist()
            entry["scale"] = float(fruit.scale)
        if fruit.vertices_world is not None and len(fruit.faces):
            relative = f"{MESHES_DIR}/{int(fruit.id)}.ply"
            mesh = trimesh.Trimesh(fruit.vertices_world, fruit.faces, process=False)
            mesh.export(out / relative)
            entry["mesh"] = relative
        entries.append(entry)
    path = out / FRUITS_FILE
    path.write_text(json.dumps(entries, indent=2))
    return path


def read_run_results(out_dir: str | Path) -> list[dict]:
    """The entries of DIR/fruits.json with `mesh` resolved to an absolute path (or None)."""
    path = Path(out_dir) / FRUITS_FILE
    try:
        entries = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise InvalidArgumentError(f"{path}: {error}", reason="BAD_RESULTS") from None
    if not isinstance(entries, list):
        raise InvalidArgumentError(f"{path}: expected a JSON list", reason="BAD_RESULTS")
    for entry in entries:
        if entry.get("mesh"):
            entry["mesh"] = str(Path(out_dir) / entry["mesh"])
    return entries
