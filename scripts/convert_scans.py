"""Writes the shipped copies of the YCB scans in data/scans/ (binary PLY, positions and faces).

Usage: .venv/bin/python scripts/convert_scans.py SOURCE_DIR [--out data/scans]

The YCB google_16k meshes come as ASCII PLY with texture coordinates and normals (~1 MB each).
The importer and the tests need positions and faces only; these are float32 in the source
(its ASCII digits are float32 values), so the binary copies hold exactly the same vertices and
triangles at a third of the size. Vertices are never merged (the pear has two distinct vertices
at one position; merging them would make a non-manifold spot).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def _read_ascii_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    lines = path.read_text().splitlines()
    end = lines.index("end_header")
    header = lines[:end]
    vertices = int(next(line for line in header if line.startswith("element vertex")).split()[-1])
    faces = int(next(line for line in header if line.startswith("element face")).split()[-1])
    properties = [line.split()[-1] for line in header if line.startswith("property float")]
    rows = np.array([line.split() for line in lines[end + 1 : end + 1 + vertices]], np.float32)
    xyz = rows[:, [properties.index(axis) for axis in ("x", "y", "z")]]
    face_rows = [line.split() for line in lines[end + 1 + vertices : end + 1 + vertices + faces]]
    if any(row[0] != "3" for row in face_rows):
        raise ValueError(f"{path}: only triangles are supported")
    return xyz, np.array([row[1:] for row in face_rows], dtype=np.int32)


def write_binary_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    face_records = np.zeros(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    face_records["n"], face_records["v"] = 3, faces
    with path.open("wb") as handle:
        handle.write(header.encode("ascii"))
        handle.write(np.ascontiguousarray(vertices, dtype="<f4").tobytes())
        handle.write(face_records.tobytes())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("--out", type=Path, default=Path("data/scans"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for source in sorted(args.source.glob("*.ply")):
        vertices, faces = _read_ascii_ply(source)
        write_binary_ply(args.out / source.name, vertices, faces)
        print(f"{source.name}: {len(vertices)} vertices, {len(faces)} faces")


if __name__ == "__main__":
    main()
