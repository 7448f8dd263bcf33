"""Import real fruit scans (PLY / OBJ / STL / OFF) into the object frame: metres, +z to the
peduncle, bounding-box centre at the origin.

Steps: load -> reject empty or degenerate meshes -> repair if open (merge vertices, drop
degenerate and duplicate faces, fill holes, fix winding and normals) -> units -> axis and centre
(`scan_frame`). Every rejection is an InvalidArgumentError that names the file, with a `reason`:
SCAN_NOT_FOUND (NotFoundError), UNSUPPORTED_FORMAT, UNREADABLE_SCAN, EMPTY_MESH, DEGENERATE_MESH,
NOT_WATERTIGHT, IMPLAUSIBLE_SIZE, BAD_UNITS, BAD_UP_AXIS.

Units rule: a fruit's largest extent is between 5 mm and 0.5 m (PLAUSIBLE_EXTENT_M). With
units="auto" the scan is read as metres when its largest extent, taken as metres, is in that
range, else as millimetres when that is; otherwise it is rejected. The two ranges do not overlap,
so the rule never has to guess. Explicit units are checked against the same range.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import trimesh

from fruitmap.errors import InvalidArgumentError, NotFoundError
from fruitmap.shapes.scan_frame import AMBIGUOUS_AXIS_CONFIDENCE, find_scan_frame, named_axis

log = logging.getLogger(__name__)

SCAN_SUFFIXES = (".ply", ".obj", ".stl", ".off")
UNIT_SCALES_M = {"m": 1.0, "mm": 1e-3}
PLAUSIBLE_EXTENT_M = (0.005, 0.5)
# Thinnest extent relative to the largest below which a scan is a sheet, not a fruit.
FLAT_RATIO = 1e-3


def _reject(path: Path, reason: str, why: str) -> InvalidArgumentError:
    return InvalidArgumentError(f"scan {path}: {why}", reason=reason, metadata={"file": path})


def load_mesh(path: Path) -> trimesh.Trimesh:
    """The raw triangle mesh stored in `path` (all parts concatenated), not yet checked."""
    if not path.is_file():
        raise NotFoundError(f"scan {path}: no such file", reason="SCAN_NOT_FOUND")
    if path.suffix.lower() not in SCAN_SUFFIXES:
        raise _reject(path, "UNSUPPORTED_FORMAT", f"expected one of {', '.join(SCAN_SUFFIXES)}")
    if path.stat().st_size == 0:
        raise _reject(path, "EMPTY_MESH", "the file is empty")
    try:
        # process=False keeps the vertices as stored: merging by position can glue two sheets.
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as error:  # trimesh raises many types for broken files
        raise _reject(path, "UNREADABLE_SCAN", f"cannot be read ({error})") from error
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise _reject(path, "EMPTY_MESH", "the file holds no triangles")
    # A fresh mesh without loader metadata (PLY raw arrays, texture coordinates).
    return trimesh.Trimesh(vertices=loaded.vertices, faces=loaded.faces, process=False)


def _check_not_degenerate(mesh: trimesh.Trimesh, path: Path) -> None:
    if len(mesh.vertices) < 4:
        raise _reject(path, "DEGENERATE_MESH", f"only {len(mesh.vertices)} vertices")
    if not np.all(np.isfinite(mesh.vertices)):
        raise _reject(path, "DEGENERATE_MESH", "vertex coordinates are not finite")
    # Extents along the principal directions: a sheet or a line has a (near) zero one.
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    spread = np.linalg.svd(centred, compute_uv=False)
    if mesh.area <= 0.0 or spread[-1] <= FLAT_RATIO * spread[0]:
        raise _reject(path, "DEGENERATE_MESH", "zero area or zero volume (flat or a line)")


def repair(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A closed, outward copy of `mesh` if cheap repairs close it (check `is_watertight`)."""
    mesh = mesh.copy()
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fill_holes(mesh)
    trimesh.repair.fix_normals(mesh)
    return mesh


def _closed_mesh(mesh: trimesh.Trimesh, path: Path) -> trimesh.Trimesh:
    if not (mesh.is_watertight and mesh.is_winding_consistent):
        mesh = repair(mesh)
        if not (mesh.is_watertight and mesh.is_winding_consistent):
            raise _reject(
                path,
                "NOT_WATERTIGHT",
                "the surface has holes or inconsistent faces that merging vertices, filling "
                "holes and fixing normals cannot close",
            )
        log.info("scan %s: repaired into a closed surface", path)
    if mesh.volume < 0.0:
        mesh.invert()
    if not mesh.volume > 0.0:
        raise _reject(path, "DEGENERATE_MESH", "the closed surface encloses no volume")
    return mesh


def unit_scale_m(extent: float, units: str, path: Path) -> float:
    """Metres per file unit for a scan whose largest extent is `extent` file units."""
    lo, hi = PLAUSIBLE_EXTENT_M
    if units == "auto":
        for scale in UNIT_SCALES_M.values():
            if lo <= extent * scale <= hi:
                return scale
        raise _reject(
            path,
            "IMPLAUSIBLE_SIZE",
            f"largest extent {extent:g} is no fruit size in metres or millimetres "
            f"({lo * 1e3:g} mm to {hi:g} m); rescale the file",
        )
    if units not in UNIT_SCALES_M:
        raise _reject(path, "BAD_UNITS", f"units must be auto, m or mm, got {units!r}")
    size_m = extent * UNIT_SCALES_M[units]
    if not lo <= size_m <= hi:
        raise _reject(
            path,
            "IMPLAUSIBLE_SIZE",
            f"in {units} the scan would be {size_m:g} m across, not a fruit "
            f"({lo * 1e3:g} mm to {hi:g} m); check the units",
        )
    return UNIT_SCALES_M[units]


def import_scan(
    path: str | Path, units: str = "auto", up_axis: str | None = None, stem_end: str = "wide"
) -> trimesh.Trimesh:
    """Scan `path` as a watertight mesh in the object frame (metres, bbox-centred, +z up).

    `up_axis` ("x", "-y", ...) names the scan axis pointing to the peduncle; None finds it
    automatically (see `fruitmap.shapes.scan_frame`). `mesh.metadata["scan_import"]` records
    T_object_scan (file units scaled to metres first), the unit scale and the axis confidence.
    """
    path = Path(path)
    if up_axis is not None:
        named_axis(up_axis)  # reject a bad name before any work
    mesh = load_mesh(path)
    _check_not_degenerate(mesh, path)
    mesh = _closed_mesh(mesh, path)
    scale_m = unit_scale_m(float(mesh.extents.max()), units, path)
    mesh.apply_scale(scale_m)
    frame = find_scan_frame(mesh, up_axis, stem_end)
    if frame.axis_confidence < AMBIGUOUS_AXIS_CONFIDENCE:
        log.warning(
            "scan %s: nearly round (axis confidence %.4f), the automatic up axis is a guess; "
            "pass up_axis",
            path,
            frame.axis_confidence,
        )
    mesh.apply_transform(frame.T_object_scan)
    mesh.metadata = {
        "scan_import": {
            "file": str(path),
            "unit_scale_m": scale_m,
            "T_object_scan": frame.T_object_scan.tolist(),
            "axis_source": frame.axis_source,
            "axis_confidence": frame.axis_confidence,
        }
    }
    return mesh


def import_scan_folder(
    folder: str | Path, units: str = "auto", up_axis: str | None = None, stem_end: str = "wide"
) -> list[tuple[Path, trimesh.Trimesh]]:
    """Every scan (PLY / OBJ / STL / OFF, sorted by name) in `folder`, imported by `import_scan`.

    The first bad scan stops the import with its error, which names the file.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise NotFoundError(f"scan folder {folder}: no such folder", reason="SCAN_NOT_FOUND")
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in SCAN_SUFFIXES)
    if not paths:
        raise InvalidArgumentError(
            f"scan folder {folder}: no {', '.join(SCAN_SUFFIXES)} files", reason="NO_SCANS"
        )
    return [(p, import_scan(p, units, up_axis, stem_end)) for p in paths]
