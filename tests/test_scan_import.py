"""Scan import: real YCB scans into the object frame, units, axes, and every rejection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from fruitmap.errors import InvalidArgumentError, NotFoundError
from fruitmap.shapes import generate_fruit
from fruitmap.shapes.scan_frame import find_scan_frame
from fruitmap.shapes.scan_import import import_scan, import_scan_folder

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

# The seven YCB scans shipped with the repository (data/scans/SOURCES.md).
SCANS = Path(__file__).resolve().parents[1] / "data" / "scans"


def _write(mesh: trimesh.Trimesh, path: Path) -> Path:
    mesh.export(path)
    return path


def _reason(path, **kwargs) -> str:
    with pytest.raises(InvalidArgumentError) as error:
        import_scan(path, **kwargs)
    assert str(path) in error.value.message
    return error.value.reason


@pytest.mark.parametrize("name", ["ycb_016_pear_google16k.ply", "ycb_013_apple_google16k.ply"])
def test_real_scan_in_mm_and_m_gives_the_same_mesh(tmp_path, name):
    raw = trimesh.load(SCANS / name, process=False)
    in_mm = raw.copy()
    in_mm.apply_scale(1000.0)
    mm_path = _write(in_mm, tmp_path / "scan_mm.ply")
    from_m = import_scan(SCANS / name, units="m")
    for units in ("mm", "auto"):
        from_mm = import_scan(mm_path, units=units)
        assert from_mm.metadata["scan_import"]["unit_scale_m"] == 1e-3
        assert np.allclose(from_mm.vertices, from_m.vertices, atol=1e-6)
    # Canonical frame: closed, bbox centred, volume of the raw scan (a rigid motion).
    assert from_m.is_watertight and np.allclose(from_m.bounds.mean(axis=0), 0.0, atol=1e-9)
    assert from_m.volume == pytest.approx(raw.volume, rel=1e-6)


def test_every_real_scan_imports_with_its_size():
    meshes = import_scan_folder(SCANS)
    assert len(meshes) == 7
    for path, mesh in meshes:
        raw = trimesh.load(path, process=False)
        assert mesh.is_watertight and mesh.volume > 0.0
        # Rotations do not change the largest vertex distance from the centroid.
        spread = np.linalg.norm(mesh.vertices - mesh.vertices.mean(0), axis=1).max()
        raw_spread = np.linalg.norm(raw.vertices - raw.vertices.mean(0), axis=1).max()
        assert spread == pytest.approx(raw_spread, rel=1e-6)


def test_elongated_scan_gets_its_long_axis_as_z():
    pear = import_scan(SCANS / "ycb_016_pear_google16k.ply")
    assert pear.extents[2] == pytest.approx(pear.extents.max())
    assert pear.metadata["scan_import"]["axis_source"] == "inertia"


def test_given_up_axis_is_used():
    apple = import_scan(SCANS / "ycb_013_apple_google16k.ply", up_axis="z")
    T_object_scan = np.array(apple.metadata["scan_import"]["T_object_scan"])
    assert np.allclose(T_object_scan[2, :3], [0.0, 0.0, 1.0])
    flipped = import_scan(SCANS / "ycb_013_apple_google16k.ply", up_axis="-z")
    assert np.allclose(
        np.array(flipped.metadata["scan_import"]["T_object_scan"])[2, :3], [0, 0, -1]
    )


@pytest.mark.parametrize(("species", "seed"), [("sweet_pepper", 1_000_003), ("strawberry", 5)])
def test_automatic_axis_recovers_plus_z_of_a_rotated_fruit(species, seed):
    mesh = generate_fruit(species, seed)
    R_scan_object = Rotation.random(random_state=seed).as_matrix()
    scanned = mesh.copy()
    T_scan_object = np.eye(4)
    T_scan_object[:3, :3], T_scan_object[:3, 3] = R_scan_object, [0.1, -0.2, 0.3]
    scanned.apply_transform(T_scan_object)
    frame = find_scan_frame(scanned)
    up_in_object = R_scan_object.T @ frame.T_object_scan[2, :3]
    assert np.degrees(np.arccos(up_in_object[2])) < 25.0
    assert frame.axis_confidence > 0.03


def test_open_mesh_with_a_small_hole_is_repaired(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    sphere.update_faces(np.arange(len(sphere.faces)) != 0)
    mesh = import_scan(_write(sphere, tmp_path / "holed.stl"), units="m", up_axis="z")
    assert mesh.is_watertight and mesh.volume > 0.0


def test_empty_and_faceless_files_are_rejected(tmp_path):
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    assert _reason(empty) == "EMPTY_MESH"
    faceless = tmp_path / "faceless.ply"
    faceless.write_text(
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
        "property float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n"
    )
    assert _reason(faceless) == "EMPTY_MESH"


def test_degenerate_meshes_are_rejected(tmp_path):
    triangle = trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], [[0, 1, 2]], process=False)
    assert _reason(_write(triangle, tmp_path / "triangle.ply")) == "DEGENERATE_MESH"
    sheet = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    sheet.vertices[:, 2] = 0.0  # a flattened box: closed by topology, no volume
    assert _reason(_write(sheet, tmp_path / "sheet.obj")) == "DEGENERATE_MESH"


def test_open_mesh_beyond_repair_is_rejected(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    sphere.update_faces(sphere.triangles_center[:, 2] < 0.01)  # a bowl with a wide opening
    assert _reason(_write(sphere, tmp_path / "bowl.ply"), units="m") == "NOT_WATERTIGHT"


def test_implausible_sizes_are_rejected(tmp_path):
    fruit = generate_fruit("sweet_pepper", 1)  # about 0.1 m
    path = _write(fruit, tmp_path / "pepper.ply")
    assert _reason(path, units="mm") == "IMPLAUSIBLE_SIZE"  # would be 0.1 mm
    huge = fruit.copy()
    huge.apply_scale(1e5)  # 10 km in metres, 10 m in mm
    huge_path = _write(huge, tmp_path / "huge.ply")
    assert _reason(huge_path) == "IMPLAUSIBLE_SIZE"
    in_mm = fruit.copy()
    in_mm.apply_scale(1000.0)
    assert _reason(_write(in_mm, tmp_path / "pepper_mm.ply"), units="m") == "IMPLAUSIBLE_SIZE"


def test_bad_arguments_and_files(tmp_path):
    path = _write(generate_fruit("strawberry", 2), tmp_path / "berry.ply")
    assert _reason(path, units="cm") == "BAD_UNITS"
    with pytest.raises(InvalidArgumentError) as error:
        import_scan(path, up_axis="up")
    assert error.value.reason == "BAD_UP_AXIS"
    cloud = tmp_path / "berry.xyz"
    cloud.write_text("0 0 0\n")
    assert _reason(cloud) == "UNSUPPORTED_FORMAT"
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"not a mesh at all\n")
    assert _reason(garbage) == "UNREADABLE_SCAN"
    with pytest.raises(NotFoundError):
        import_scan(tmp_path / "missing.ply")


def test_folder_import(tmp_path):
    for seed, suffix in [(3, "ply"), (4, "stl")]:
        _write(generate_fruit("strawberry", seed), tmp_path / f"berry_{seed}.{suffix}")
    (tmp_path / "notes.txt").write_text("not a scan")
    imported = import_scan_folder(tmp_path, units="m", up_axis="z")
    assert [p.name for p, _ in imported] == ["berry_3.ply", "berry_4.stl"]
    (tmp_path / "zz_empty.obj").write_bytes(b"")
    with pytest.raises(InvalidArgumentError, match=r"zz_empty\.obj"):
        import_scan_folder(tmp_path)
    with pytest.raises(NotFoundError):
        import_scan_folder(tmp_path / "no_such_folder")
    empty_dir = tmp_path / "none"
    empty_dir.mkdir()
    with pytest.raises(InvalidArgumentError) as error:
        import_scan_folder(empty_dir)
    assert error.value.reason == "NO_SCANS"


def test_cli_writes_object_frame_meshes(tmp_path):
    import json

    from fruitmap.cli.main import main

    scans, out = tmp_path / "scans", tmp_path / "out"
    scans.mkdir()
    berry = generate_fruit("strawberry", 6)
    berry.apply_scale(1000.0)  # a scan in millimetres
    _write(berry, scans / "berry.stl")
    assert main(["scans", "import", str(scans), "--out", str(out), "--up-axis", "z"]) == 0
    record = json.loads((out / "scans.json").read_text())[0]
    assert record["unit_scale_m"] == 1e-3 and record["mesh"] == "berry.ply"
    mesh = trimesh.load(out / "berry.ply", process=False)
    original = generate_fruit("strawberry", 6)
    # Same up axis, so the same height; the turn about z follows the principal axes.
    assert mesh.extents[2] == pytest.approx(original.extents[2], abs=1e-6)
    assert mesh.volume == pytest.approx(original.volume, rel=1e-5)
    assert main(["scans", "import", str(tmp_path / "missing"), "--out", str(out)]) != 0
