"""`fruitmap scans import`: real scans into object-frame meshes (for `synth --fruit-meshes`)."""

from __future__ import annotations

import json
from pathlib import Path


def register(subparsers) -> None:
    scans = subparsers.add_parser("scans", help="bring real fruit scans into the object frame")
    which = scans.add_subparsers(dest="scans_command", metavar="ACTION", required=True)
    imp = which.add_parser(
        "import",
        help="import every PLY/OBJ/STL/OFF scan in a folder; write object-frame PLYs",
        description="Metres, bounding-box centre at the origin, +z to the peduncle "
        "(rules in docs/priors.md). Writes OUT/<name>.ply and OUT/scans.json.",
    )
    imp.add_argument("folder", help="folder with the scans")
    imp.add_argument("--out", required=True, help="output folder")
    imp.add_argument("--units", default="auto", choices=["auto", "m", "mm"])
    imp.add_argument("--up-axis", help="scan axis to the peduncle: x, y, z, -x, -y, -z")
    imp.add_argument(
        "--stem-end",
        default="wide",
        choices=["wide", "narrow"],
        help="automatic axis: is the stem at the wide end (pepper, strawberry) or narrow (pear)",
    )
    imp.set_defaults(func=run_import)


def run_import(args) -> int:
    from fruitmap.shapes.scan_import import import_scan_folder

    out = Path(args.out)
    imported = import_scan_folder(args.folder, args.units, args.up_axis, args.stem_end)
    out.mkdir(parents=True, exist_ok=True)
    records = []
    for path, mesh in imported:
        target = out / f"{path.stem}.ply"
        mesh.export(target)
        info = dict(mesh.metadata["scan_import"])
        info["mesh"] = target.name
        info["extents_mm"] = [round(float(e) * 1e3, 2) for e in mesh.extents]
        records.append(info)
        print(
            f"{path.name}: {info['extents_mm']} mm, axis {info['axis_source']} "
            f"(confidence {info['axis_confidence']:.3f}) -> {target}"
        )
    (out / "scans.json").write_text(json.dumps(records, indent=2))
    return 0
