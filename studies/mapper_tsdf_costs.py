"""What the mapper's TSDF volumes (fruitmap.mapper.map.tsdf_volume) cost on 2 CPU cores.

Usage:
    .venv/bin/fruitmap synth --out /tmp/seq --fruits 10 --frames 300 --seed 0
    .venv/bin/python studies/mapper_tsdf_costs.py --sequence /tmp/seq [--row-m 2.0] [--fruit 4]

On the frames whose camera lies within the first `--row-m` metres of the row (640x480):
1. background volume (1 cm, colour; the pixels of instance label 0): integrate of the full frame
   and of its depth and colour subsampled 2x (every second pixel, 320x240, K halved), and how far
   the 2x surface lies from the full one, both ways;
2. one fruit volume (3 mm, geometry; the pixels of the labels that frame_labels.json maps to the
   true fruit): integrate of the full-size frame with only the fruit's pixels non-zero, of a crop
   around the mask with shifted intrinsics, and of the crop with Open3D's own every-4th-pixel
   block lookup (what the wrapper avoids for sparse frames); its surface against the true mesh;
3. surface_points (ours, numpy) against Open3D's extract_point_cloud, and mesh(), for the fruit
   and for the background;
4. memory: one fruit volume, the background per metre of row; the hash map's capacity growth from
   the default initial_blocks, checked block for block against a volume that never grew.

Integration times are the median over the frames (each frame integrated once); extraction
times the median of repeated calls. Open3D is limited to 2 threads (o3d.utility.set_max_threads:
Open3D 0.20 uses TBB, OMP_NUM_THREADS does not bind it); torch is not used. Prints markdown.
"""

from __future__ import annotations

import argparse
import io
import time
from pathlib import Path

import numpy as np

THREADS = 2


def _median_ms(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def _timed_ms(call, *args) -> float:
    start = time.perf_counter()
    call(*args)
    return 1e3 * (time.perf_counter() - start)


def _distances(queries: np.ndarray, points: np.ndarray) -> np.ndarray:
    from scipy.spatial import cKDTree

    if len(queries) == 0 or len(points) == 0:
        return np.full(len(queries), np.inf)
    return cKDTree(points).query(queries)[0]


def _mask_crop(mask: np.ndarray, margin: int = 8) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of the mask's bounding box grown by `margin` pixels, inside the image."""
    v, u = np.nonzero(mask)
    height, width = mask.shape
    return (
        max(0, int(u.min()) - margin),
        max(0, int(v.min()) - margin),
        min(width, int(u.max()) + 1 + margin),
        min(height, int(v.max()) + 1 + margin),
    )


def _o3d_points(volume) -> np.ndarray:
    """Open3D's own zero-crossing points (strictly above weight 0.5: seen at least once)."""
    cloud = volume._grid.extract_point_cloud(0.5)
    return cloud.point.positions.numpy().astype(np.float64)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequence", type=Path, default=Path("/tmp/seq"))
    parser.add_argument("--row-m", type=float, default=2.0)
    parser.add_argument("--fruit", type=int, default=4, help="true fruit id")
    args = parser.parse_args()

    import open3d as o3d
    import trimesh

    from fruitmap.map_resolution import FRUIT_VOXEL_M
    from fruitmap.mapper.map import tsdf_volume
    from fruitmap.mapper.map.tsdf_volume import TsdfVolume
    from fruitmap.sequence import Sequence

    o3d.utility.set_max_threads(THREADS)
    sequence = Sequence(args.sequence)
    K = sequence.camera.K
    start_x = sequence.T_world_camera[0, 0, 3]
    indices = [
        i
        for i in range(len(sequence))
        if abs(sequence.T_world_camera[i, 0, 3] - start_x) <= args.row_m
    ]
    frames = [sequence[i] for i in indices]
    travel_m = float(np.ptp([f.T_world_camera[0, 3] for f in frames]))
    labels = sequence.groundtruth.frame_labels
    rows: list[tuple[str, str, str]] = []

    # 1. Background at 1 cm with colour, full frame against 2x subsampled.
    K_half = K.copy()
    K_half[:2] /= 2.0  # pixel (2i, 2j) becomes (i, j): fx, fy, cx, cy all halve
    full = TsdfVolume(voxel_m=0.01, with_color=True)
    half = TsdfVolume(voxel_m=0.01, with_color=True)
    full_ms, half_ms, growth = [], [], []
    for frame in frames:
        background = frame.instances == 0
        depth = np.where(background, frame.depth_m, 0.0).astype(np.float32)
        capacity = full._grid.hashmap().capacity()
        full_ms.append(_timed_ms(full.integrate, depth, K, frame.T_world_camera, frame.color))
        if full._grid.hashmap().capacity() != capacity:
            growth.append((capacity, full._grid.hashmap().capacity(), full_ms[-1]))
        depth_half = np.ascontiguousarray(depth[::2, ::2])
        color_half = np.ascontiguousarray(frame.color[::2, ::2])
        half_ms.append(
            _timed_ms(half.integrate, depth_half, K_half, frame.T_world_camera, color_half)
        )
    # The same frames with every frame's blocks from every pixel (as sparse frames get them).
    exact = TsdfVolume(voxel_m=0.01, with_color=True)
    exact_ms = []
    sparse_pixels = tsdf_volume.SPARSE_PIXELS
    tsdf_volume.SPARSE_PIXELS = 10**9
    try:
        for frame in frames:
            depth = np.where(frame.instances == 0, frame.depth_m, 0.0).astype(np.float32)
            exact_ms.append(_timed_ms(exact.integrate, depth, K, frame.T_world_camera, frame.color))
    finally:
        tsdf_volume.SPARSE_PIXELS = sparse_pixels
    exact_points = exact.surface_points()
    # The same frames into a volume that never grows: same blocks, same values? (The map grows
    # when size + the frame's keys, old ones included, exceed its capacity: hence 2x.)
    sized = TsdfVolume(voxel_m=0.01, with_color=True, initial_blocks=2 * full.block_count())
    for frame in frames:
        depth = np.where(frame.instances == 0, frame.depth_m, 0.0).astype(np.float32)
        sized.integrate(depth, K, frame.T_world_camera, frame.color)
    grown, never_grown = full.to_arrays(), sized.to_arrays()
    same = all(
        np.array_equal(grown[name], never_grown[name])
        for name in ("block_keys", "tsdf", "weight", "color")
    )
    assert sized._grid.hashmap().capacity() == 2 * full.block_count(), "it grew"
    points_full, points_half = full.surface_points(), half.surface_points()
    half_to_full = _distances(points_half, points_full)
    full_to_half = _distances(points_full, points_half)
    rows += [
        (
            "background 1 cm + colour: integrate 640x480",
            f"{np.median(full_ms):.1f} ms",
            f"{len(frames)} frames over {travel_m:.2f} m; p90 {np.percentile(full_ms, 90):.1f} ms",
        ),
        (
            "background: integrate 320x240 (2x subsampled)",
            f"{np.median(half_ms):.1f} ms",
            f"p90 {np.percentile(half_ms, 90):.1f} ms",
        ),
        (
            "background: 2x surface -> full surface",
            f"{100 * np.mean(half_to_full <= 0.01):.1f} % within 1 voxel",
            f"median {1e3 * np.median(half_to_full):.1f} mm, p95 "
            f"{1e3 * np.percentile(half_to_full, 95):.1f} mm ({len(points_half)} points)",
        ),
        (
            "background: full surface -> 2x surface",
            f"{100 * np.mean(full_to_half <= 0.01):.1f} % within 1 voxel",
            f"median {1e3 * np.median(full_to_half):.1f} mm, p95 "
            f"{1e3 * np.percentile(full_to_half, 95):.1f} mm ({len(points_full)} points)",
        ),
        (
            "background: integrate 640x480, blocks from every pixel",
            f"{np.median(exact_ms):.1f} ms",
            f"{exact.block_count()} blocks and {len(exact_points)} surface points, against "
            f"{full.block_count()} and {len(points_full)} from Open3D's every-4th-pixel lookup",
        ),
        (
            "background: hash map growth (default initial_blocks)",
            " -> ".join([str(growth[0][0])] + [str(g[1]) for g in growth]) if growth else "none",
            "integrate on the growing frames: "
            + ", ".join(f"{g[2]:.0f} ms" for g in growth)
            + f"; same blocks and values as a never-grown volume: {same}",
        ),
    ]

    # 2. One fruit at 3 mm: masked full-size frame, crop, crop with Open3D's strided lookup.
    truth = sequence.groundtruth.fruit(args.fruit)
    seen = [
        (frame, [label for label, fruit in labels[i].items() if fruit == args.fruit])
        for i, frame in zip(indices, frames, strict=True)
    ]
    seen = [(frame, fruit_labels) for frame, fruit_labels in seen if fruit_labels]
    volumes = {
        name: TsdfVolume(voxel_m=FRUIT_VOXEL_M, with_color=False)
        for name in ("masked full frame", "crop", "crop, Open3D lookup")
    }
    fruit_ms: dict[str, list[float]] = {name: [] for name in volumes}
    mask_pixels, crop_sizes, missed = [], [], []
    for frame, fruit_labels in seen:
        mask = np.isin(frame.instances, fruit_labels)
        depth = np.where(mask, frame.depth_m, 0.0).astype(np.float32)
        x0, y0, x1, y1 = _mask_crop(mask)
        crop = np.ascontiguousarray(depth[y0:y1, x0:x1])
        K_crop = K.copy()
        K_crop[0, 2] -= x0
        K_crop[1, 2] -= y0
        mask_pixels.append(int(mask.sum()))
        # Which of this frame's blocks would Open3D's every-4th-pixel lookup find?
        probe = volumes["crop"]
        T_camera_world = np.linalg.inv(frame.T_world_camera)
        every = probe._band_blocks(crop, crop > 0, K_crop, T_camera_world).numpy()
        strided = probe._grid.compute_unique_block_coordinates(
            o3d.t.geometry.Image(o3d.core.Tensor(crop)),
            o3d.core.Tensor(K_crop),
            o3d.core.Tensor(T_camera_world),
            1.0,
            2.0,
            probe.truncation_voxels,
        ).numpy()
        missed.append(1.0 - len({*map(tuple, every)} & {*map(tuple, strided)}) / len(every))
        crop_sizes.append((x1 - x0) * (y1 - y0))
        T = frame.T_world_camera
        fruit_ms["masked full frame"].append(
            _timed_ms(volumes["masked full frame"].integrate, depth, K, T)
        )
        fruit_ms["crop"].append(_timed_ms(volumes["crop"].integrate, crop, K_crop, T))
        sparse_pixels = tsdf_volume.SPARSE_PIXELS
        tsdf_volume.SPARSE_PIXELS = 0  # every frame through Open3D's every-4th-pixel lookup
        try:
            fruit_ms["crop, Open3D lookup"].append(
                _timed_ms(volumes["crop, Open3D lookup"].integrate, crop, K_crop, T)
            )
        finally:
            tsdf_volume.SPARSE_PIXELS = sparse_pixels
    fruit = volumes["crop"]
    mesh = trimesh.load(truth.mesh_path, force="mesh", process=False)
    truth_points = np.asarray(mesh.sample(300_000, seed=0))
    extents_cm = 100 * np.ptp(mesh.vertices, axis=0)
    crop_points = fruit.surface_points()
    to_truth = _distances(crop_points, truth_points)
    full_vs_crop = _distances(volumes["masked full frame"].surface_points(), crop_points)
    strided_points = volumes["crop, Open3D lookup"].surface_points()
    rows.append(
        (
            f"fruit {args.fruit}: seen in",
            f"{len(seen)} frames",
            f"extents {' x '.join(f'{e:.1f}' for e in extents_cm)} cm; mask median "
            f"{np.median(mask_pixels):.0f} px, crop median {np.median(crop_sizes):.0f} px",
        )
    )
    for name, volume in volumes.items():
        rows.append(
            (
                f"fruit 3 mm: integrate, {name}",
                f"{np.median(fruit_ms[name]):.2f} ms",
                f"p90 {np.percentile(fruit_ms[name], 90):.2f} ms; {volume.block_count()} blocks",
            )
        )
    rows += [
        (
            "fruit: masked full frame vs crop surface",
            f"max {1e3 * full_vs_crop.max():.4f} mm",
            f"{len(crop_points)} points each",
        ),
        (
            "fruit: one frame's blocks that Open3D's lookup misses",
            f"median {100 * np.median(missed):.0f} %",
            f"max {100 * np.max(missed):.0f} % (the blocks only the mask's rim reaches)",
        ),
        (
            "fruit: Open3D lookup surface",
            f"{len(strided_points)} points",
            f"against {len(crop_points)} with all pixels' blocks",
        ),
        (
            "fruit: surface -> true mesh",
            f"median {1e3 * np.median(to_truth):.2f} mm",
            f"p95 {1e3 * np.percentile(to_truth, 95):.2f} mm, "
            f"{100 * np.mean(to_truth <= FRUIT_VOXEL_M):.1f} % within 1 voxel (noisy depth, "
            "segmenter-like masks)",
        ),
    ]

    # 3. Extraction: ours against Open3D's points, and marching cubes.
    for label, volume, repeats in (("fruit", fruit, 15), ("background", full, 5)):
        ours = volume.surface_points()
        theirs = _o3d_points(volume)
        gap = max(_distances(ours, theirs).max(), _distances(theirs, ours).max())
        vertices, faces, _ = volume.mesh()
        raw_mesh_ms = _median_ms(lambda v=volume: v._grid.extract_triangle_mesh(0.5), repeats)
        rows += [
            (
                f"{label}: surface_points (numpy edge crossings)",
                f"{_median_ms(volume.surface_points, repeats):.1f} ms",
                f"{len(ours)} points",
            ),
            (
                f"{label}: Open3D extract_point_cloud",
                f"{_median_ms(lambda v=volume: _o3d_points(v), repeats):.1f} ms",
                f"{len(theirs)} points, farthest from ours {1e3 * gap:.4f} mm",
            ),
            (
                f"{label}: mesh() (Open3D marching cubes + canonical order)",
                f"{_median_ms(volume.mesh, repeats):.1f} ms",
                f"{len(vertices)} vertices, {len(faces)} faces; Open3D's call alone "
                f"{raw_mesh_ms:.1f} ms",
            ),
        ]
    rows.append(
        (
            "fruit: surface_points(max_points=2000)",
            f"{_median_ms(lambda: fruit.surface_points(2000, rng=0), 15):.1f} ms",
            "",
        )
    )

    # Growing a large background (~20 m of row at the density above): ours against Open3D's.
    o3c = o3d.core
    blocks = 8000
    keys = o3c.Tensor(np.stack(np.unravel_index(np.arange(blocks), (40, 20, 10)), 1).astype("i4"))
    more = o3c.Tensor(np.array([[100, 0, i] for i in range(10)], np.int32))
    grow_ms: dict[str, list[float]] = {"ours": [], "open3d": []}
    for _ in range(3):
        for name, times in grow_ms.items():
            volume = TsdfVolume(voxel_m=0.01, with_color=True, initial_blocks=blocks)
            volume._grid.hashmap().activate(keys)
            if name == "ours":  # as integrate does: make room, then Open3D activates
                times.append(
                    _timed_ms(
                        lambda v=volume: v._make_room(more) or v._grid.hashmap().activate(more)
                    )
                )
            else:
                times.append(_timed_ms(volume._grid.hashmap().activate, more))
            assert volume._grid.hashmap().capacity() == 2 * blocks
            del volume
    rows.append(
        (
            f"growing a full {blocks}-block colour volume to {2 * blocks}",
            f"{np.median(grow_ms['ours']):.0f} ms",
            f"Open3D's own rehash {np.median(grow_ms['open3d']):.0f} ms (medians of 3)",
        )
    )

    # 4. Memory and checkpoints.
    checkpoint = io.BytesIO()
    np.savez(checkpoint, **fruit.to_arrays())
    rows += [
        (
            "fruit: to_arrays / from_arrays",
            f"{_median_ms(fruit.to_arrays, 15):.2f} / "
            f"{_median_ms(lambda: TsdfVolume.from_arrays(fruit.to_arrays()), 15):.2f} ms",
            f"uncompressed .npz {checkpoint.tell() / 1e6:.2f} MB",
        )
    ]
    rows += [
        (
            "fruit volume memory",
            f"{fruit.memory_bytes() / 1e6:.2f} MB",
            f"capacity {fruit._grid.hashmap().capacity()} blocks (initial 64, the default), "
            f"{fruit.block_count()} in use = "
            f"{fruit.block_count() * fruit.bytes_per_block() / 1e6:.2f} MB",
        ),
        (
            "background memory per metre of row",
            f"{full.memory_bytes() / 1e6 / travel_m:.1f} MB/m",
            f"capacity {full._grid.hashmap().capacity()} blocks; in use {full.block_count()} = "
            f"{full.block_count() * full.bytes_per_block() / 1e6 / travel_m:.1f} MB/m; 2x "
            f"subsampled in use {half.block_count() * half.bytes_per_block() / 1e6 / travel_m:.1f}"
            " MB/m",
        ),
    ]

    print(f"open3d {o3d.__version__}, {o3d.utility.get_max_threads()} threads; {args.sequence}")
    print()
    print("| quantity | value | notes |")
    print("| --- | --- | --- |")
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
