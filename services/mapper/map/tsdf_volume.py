"""One TSDF volume (the 1 cm background with colour, or a 3 mm fruit submap) on Open3D's tensor
VoxelBlockGrid, world frame, metres.

What Open3D 0.20's grid does that this wrapper relies on or works around (numbers from
studies/mapper_tsdf_costs.py, 2 cores):
- Its block buffers are allocated (and zeroed) at the hash map's capacity, which is what
  `memory_bytes` counts. Its integrate activates the frame's blocks itself and, when size + the
  frame's keys exceed the capacity, rehashes slowly (0.5-1.4 s at 8000 colour blocks, one
  frame's stall); the grid is grown here beforehand instead (2x, 0.1 s at 8000 blocks), so
  `initial_blocks` is only a hint and a long row never fails or drops a block.
- Its integration reads the depth of pixel floor(u), not of the nearest pixel centre round(u):
  the intrinsics handed to it are shifted by half a pixel (the bias moved a sphere by 0.5 mm).
- Its block lookup from a depth image samples every 4th pixel: in a view of a fruit it missed
  13 % of the blocks (median; up to 39 %), those only the mask's rim reaches, and it raises
  when no sampled pixel is valid. Frames with few valid pixels (a fruit's crop) take their
  blocks from every pixel; whole frames keep Open3D's lookup (every pixel: ~20 ms, +3 % blocks).
- Its point extraction tests t0 * t1 < 0 (a surface exactly through voxels vanishes), raises on
  a geometry-only grid with no surface and orders points by thread timing; surface_points finds
  the same edge crossings in numpy, as fast or faster (background of 2 m: 8-10 ms, not 11-22).
- A weight counts the frames that updated a voxel; its extraction thresholds are strict.
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np

from fruitmap.errors import InvalidArgumentError

CHECKPOINT_VERSION = 1

# Up to this many valid pixels a frame's blocks come from every pixel (_band_blocks: ~0.5 ms
# for a fruit's 5-6k pixels, ~20 ms for a whole frame); above, from Open3D's every-4th-pixel
# lookup (2-3 ms on a whole 640x480 frame). A 10 cm fruit at 0.4 m covers about 19k pixels.
SPARSE_PIXELS = 20_000


def _bad(message: str, reason: str) -> InvalidArgumentError:
    return InvalidArgumentError(message, reason=reason)


def _checked_intrinsics(K: Any) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all():
        raise _bad(f"K must be a finite 3x3 matrix, got shape {K.shape}", "BAD_INTRINSICS")
    if not (K[0, 0] > 0 and K[1, 1] > 0) or K[0, 1] != 0 or K[1, 0] != 0:
        # Open3D reads only fx, fy, cx, cy: a skew would be dropped silently.
        raise _bad("K needs fx, fy > 0 and no skew", "BAD_INTRINSICS")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise _bad("the last row of K must be (0, 0, 1)", "BAD_INTRINSICS")
    return K


def _checked_device(o3c: Any, device: str):
    try:
        parsed = o3c.Device(str(device))
    except RuntimeError:
        parsed = None
    if parsed is None or (
        parsed.get_type() == o3c.Device.DeviceType.CUDA
        and parsed.get_id() >= o3c.cuda.device_count()
    ):
        raise _bad(f"Open3D cannot use device {device!r}", "DEVICE_UNAVAILABLE")
    return parsed


def _camera_from_world(T_world_camera: Any) -> np.ndarray:
    """T_camera_world of a rigid T_world_camera, checked."""
    T = np.asarray(T_world_camera, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise _bad(f"T_world_camera must be a finite 4x4 matrix, got {T.shape}", "BAD_POSE")
    R = T[:3, :3]
    rigid = np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9) and np.allclose(
        R.T @ R, np.eye(3), atol=1e-5
    )
    if not rigid or np.linalg.det(R) <= 0:
        raise _bad(
            "T_world_camera must be a rigid transform (rotation and translation)", "BAD_POSE"
        )
    T_camera_world = np.eye(4)
    T_camera_world[:3, :3] = R.T
    T_camera_world[:3, 3] = -R.T @ T[:3, 3]
    return T_camera_world


def _check_min_weight(min_weight: float) -> None:
    # Voxels never seen hold tsdf 0 and weight 0: they must not count as surface.
    if not min_weight > 0:
        raise _bad(f"min_weight must be > 0, got {min_weight}", "BAD_MIN_WEIGHT")


def _block_codes(keys: np.ndarray) -> np.ndarray:
    """One int64 per block key, ordered as the keys are lexicographically (21 bits per axis)."""
    keys = np.asarray(keys, dtype=np.int64) + (1 << 20)
    return (keys[:, 0] << 42) | (keys[:, 1] << 21) | keys[:, 2]


def _canonical_mesh(
    vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Vertices sorted by position, faces by their indices: the same volume, the same arrays."""
    order = np.lexsort(vertices.T[::-1])
    new_index = np.empty(len(order), dtype=np.int64)
    new_index[order] = np.arange(len(order))
    faces = new_index[faces]
    # Rotate each face to start at its smallest index (orientation kept), then sort the faces.
    first = np.argmin(faces, axis=1)
    faces = np.take_along_axis(faces, (first[:, None] + np.arange(3)) % 3, axis=1)
    faces = faces[np.lexsort(faces.T[::-1])]
    colors = None if colors is None else colors[order]
    return vertices[order], faces.astype(np.int32), colors


class TsdfVolume:
    """A TSDF on a sparse grid of voxel blocks; integrates depth frames, yields surfaces."""

    def __init__(
        self,
        *,
        voxel_m: float,
        truncation_voxels: float = 3,
        block_resolution: int = 8,
        with_color: bool,
        initial_blocks: int = 64,
        depth_range_m: tuple[float, float] = (0.4, 1.3),
        device: str = "CPU:0",
    ):
        import open3d as o3d
        import open3d.core as o3c

        depth_min, depth_max = (float(v) for v in depth_range_m)
        if not (np.isfinite(voxel_m) and voxel_m > 0):
            raise _bad(f"voxel_m must be > 0, got {voxel_m}", "BAD_VOXEL_SIZE")
        if not (np.isfinite(truncation_voxels) and truncation_voxels >= 1):
            raise _bad(f"truncation_voxels must be >= 1, got {truncation_voxels}", "BAD_TRUNCATION")
        if int(block_resolution) != block_resolution or block_resolution < 2:
            raise _bad(
                f"block_resolution must be an integer >= 2, got {block_resolution}",
                "BAD_BLOCK_RESOLUTION",
            )
        if not (np.isfinite(depth_max) and 0 <= depth_min < depth_max):
            raise _bad(
                f"depth_range_m must be 0 <= min < max, got {depth_range_m}", "BAD_DEPTH_RANGE"
            )
        self._o3d, self._o3c = o3d, o3c
        self._device = _checked_device(o3c, device)
        self.voxel_m = float(voxel_m)
        self.truncation_voxels = float(truncation_voxels)
        self.block_resolution = int(block_resolution)
        self.with_color = bool(with_color)
        self.depth_range_m = (depth_min, depth_max)
        self._names = ("tsdf", "weight", "color") if self.with_color else ("tsdf", "weight")
        self._grid = self._new_grid(max(1, int(initial_blocks)))

    def _new_grid(self, capacity: int):
        o3c = self._o3c
        return self._o3d.t.geometry.VoxelBlockGrid(
            list(self._names),
            [o3c.float32] * len(self._names),
            [[3] if name == "color" else [1] for name in self._names],
            voxel_size=self.voxel_m,
            block_resolution=self.block_resolution,
            block_count=capacity,
            device=self._device,
        )

    # -- integration ----------------------------------------------------------------------------

    def integrate(
        self,
        depth_m: np.ndarray,
        K: np.ndarray,
        T_world_camera: np.ndarray,
        color: np.ndarray | None = None,
    ) -> None:
        """Fuse one depth frame (z along the optical axis, metres, 0 = none), OpenCV camera.

        The frame may be a crop with K shifted by the crop's origin. Depth outside the depth
        range, or not finite, counts as no measurement. A colour volume needs `color` (H, W, 3)
        uint8; a geometry-only volume ignores it.
        """
        depth = np.asarray(depth_m)
        if depth.ndim != 2 or depth.size == 0:
            raise _bad(f"depth_m must be a non-empty (H, W) image, got {depth.shape}", "BAD_DEPTH")
        if not np.issubdtype(depth.dtype, np.floating):
            # Integer depth is sensor units (mm), not metres; it would all fall out of range.
            raise _bad(f"depth_m must hold metres as floats, got {depth.dtype}", "BAD_DEPTH")
        K = _checked_intrinsics(K)
        T_camera_world = _camera_from_world(T_world_camera)
        color = self._checked_color(color, depth.shape)

        depth_min, depth_max = self.depth_range_m
        with np.errstate(invalid="ignore"):
            valid = (depth >= depth_min) & (depth <= depth_max)
        valid_count = int(np.count_nonzero(valid))
        if valid_count == 0:
            return  # Open3D raises on a frame that touches no block
        depth = np.ascontiguousarray(np.where(valid, depth, 0.0), dtype=np.float32)

        o3c = self._o3c
        depth_image = self._image(depth)
        T_camera_world_t = o3c.Tensor(T_camera_world, o3c.float64)
        # Open3D keeps depth < its depth_max; one float32 step above ours keeps ours.
        o3d_depth_max = float(np.nextafter(np.float32(depth_max), np.float32(np.inf)))
        blocks = None
        if valid_count > SPARSE_PIXELS:
            # Raises when none of its every-4th pixels is valid (a thin mask): then do it exactly.
            with contextlib.suppress(RuntimeError):
                blocks = self._grid.compute_unique_block_coordinates(
                    depth_image,
                    o3c.Tensor(K, o3c.float64),
                    T_camera_world_t,
                    1.0,
                    o3d_depth_max,
                    self.truncation_voxels,
                )
        if blocks is None:
            blocks = self._band_blocks(depth, valid, K, T_camera_world)
        self._make_room(blocks)

        # Open3D samples pixel floor(u); with cx, cy shifted by half a pixel that is round(u),
        # the pixel whose centre is nearest (pixel centres are integers, fruitmap.geometry.camera).
        K_sample = K.copy()
        K_sample[:2, 2] += 0.5
        K_sample_t = o3c.Tensor(K_sample, o3c.float64)
        common = (T_camera_world_t, 1.0, o3d_depth_max, self.truncation_voxels)
        if self.with_color:
            # Float colour is read as [0, 1] and stored x 255.
            color_image = self._image(color.astype(np.float32) * np.float32(1.0 / 255.0))
            self._grid.integrate(blocks, depth_image, color_image, K_sample_t, K_sample_t, *common)
        else:
            self._grid.integrate(blocks, depth_image, K_sample_t, *common)

    def _checked_color(self, color: Any, shape: tuple[int, ...]) -> np.ndarray | None:
        if not self.with_color:
            return None
        if color is None:
            # Integrating depth alone would still count the frame in the colour's running mean.
            raise _bad("this volume keeps colour: integrate needs `color`", "COLOR_REQUIRED")
        color = np.asarray(color)
        if color.dtype != np.uint8:
            raise _bad(f"color must be uint8 RGB, got {color.dtype}", "BAD_COLOR")
        if color.shape != (*shape, 3):
            raise _bad(
                f"color {color.shape} does not match depth {shape} (needs (H, W, 3))",
                "SIZE_MISMATCH",
            )
        return color

    def _image(self, array: np.ndarray):
        tensor = self._o3c.Tensor.from_numpy(np.ascontiguousarray(array))
        return self._o3d.t.geometry.Image(tensor.to(self._device))

    def _make_room(self, blocks) -> None:
        """Grow the grid here, so that Open3D's integrate never rehashes it itself.

        Its integrate activates the frame's blocks and rehashes when size + all the frame's
        keys (old ones included) exceed the capacity; that rehash copied blocks at ~0.1 ms
        each (8000 colour blocks: 1.2 s, one frame's stall), _grow about 10x faster.
        """
        hashmap = self._grid.hashmap()
        needed = hashmap.size() + len(blocks)
        if needed > hashmap.capacity():
            self._grow(max(2 * hashmap.capacity(), needed))

    def _grow(self, capacity: int) -> None:
        if self._device.get_type() != self._o3c.Device.DeviceType.CPU:
            keys, values = self._active_blocks(self._names)
            grid = self._new_grid(capacity)
            self._write_blocks(grid, keys, values)
            self._grid = grid
            return
        old = self._grid.hashmap()
        old_indices = old.active_buf_indices().numpy().astype(np.int64)
        keys = old.key_tensor().numpy()[old_indices]
        grid = self._new_grid(capacity)
        new_indices, _ = grid.hashmap().activate(self._o3c.Tensor(keys))
        new_indices = new_indices.numpy().astype(np.int64)
        # Straight from buffer to buffer, a few hundred blocks at a time: one full-size
        # temporary would cost as much again in fresh pages (~3 ms per MB here).
        for name in self._names:
            source, target = self._grid.attribute(name).numpy(), grid.attribute(name).numpy()
            for start in range(0, len(keys), 256):
                chunk = slice(start, start + 256)
                target[new_indices[chunk]] = source[old_indices[chunk]]
        self._grid = grid

    def _write_blocks(self, grid, keys: np.ndarray, values: dict[str, np.ndarray]) -> None:
        """Activate `keys` (all new) in `grid` and set their voxels to `values`."""
        o3c = self._o3c
        buffer_indices, inserted = grid.hashmap().activate(
            o3c.Tensor(np.ascontiguousarray(keys, dtype=np.int32)).to(self._device)
        )
        if not bool(inserted.cpu().numpy().all()):
            raise _bad("a block key appears twice", "BAD_CHECKPOINT")
        if self._device.get_type() == o3c.Device.DeviceType.CPU:
            # Through numpy views of Open3D's buffers: a plain memory copy.
            indices = buffer_indices.numpy().astype(np.int64)
            for name, value in values.items():
                grid.attribute(name).numpy()[indices] = value
        else:
            indices = buffer_indices.to(o3c.int64)
            for name, value in values.items():
                grid.attribute(name)[indices] = o3c.Tensor(value).to(self._device)

    def _band_blocks(self, depth: np.ndarray, valid: np.ndarray, K: np.ndarray, T_camera_world):
        """(M, 3) int32 keys of the blocks that the valid pixels' truncation bands meet.

        Each ray is sampled at most 2 voxels apart over +-truncation around its depth, so only a
        block that a band clips at a corner between two samples can be missed.
        """
        v, u = np.nonzero(valid)
        x_camera = ((u - K[0, 2]) / K[0, 0]).astype(np.float32)
        y_camera = ((v - K[1, 2]) / K[1, 1]).astype(np.float32)
        z = depth[v, u]
        R_world_camera = T_camera_world[:3, :3].T
        origin_world = -R_world_camera @ T_camera_world[:3, 3]
        block_m = self.voxel_m * self.block_resolution
        samples = int(np.ceil(self.truncation_voxels)) + 1
        offsets = np.linspace(-1.0, 1.0, samples, dtype=np.float32)
        band_offsets = offsets * np.float32(self.truncation_voxels * self.voxel_m)
        # Per world axis, in block units, 1-D float32 arrays (several times faster in numpy
        # than (N, samples, 3) arrays): the sample points and their block keys.
        keys, low, extent = [], [], []
        for axis in range(3):
            r = (R_world_camera[axis] / block_m).astype(np.float32)
            direction = r[0] * x_camera + r[1] * y_camera + r[2]
            at_depth = np.float32(origin_world[axis] / block_m) + direction * z
            key = np.floor(at_depth[:, None] + direction[:, None] * band_offsets).astype(np.int64)
            key = key.ravel()
            keys.append(key)
            low.append(int(key.min()))
            extent.append(int(key.max()) - low[-1] + 1)
        # A frame's blocks fill a small box of keys: marking a dense box beats unique().
        flat = ((keys[0] - low[0]) * extent[1] + (keys[1] - low[1])) * extent[2] + (
            keys[2] - low[2]
        )
        if extent[0] * extent[1] * extent[2] <= 1 << 22:
            occupied = np.zeros(extent[0] * extent[1] * extent[2], dtype=bool)
            occupied[flat] = True
            flat = np.flatnonzero(occupied)
        else:
            flat = np.unique(flat)
        unique_keys = np.stack(np.unravel_index(flat, extent), axis=1) + np.array(low)
        return self._o3c.Tensor(unique_keys.astype(np.int32)).to(self._device)

    # -- surfaces -------------------------------------------------------------------------------

    def surface_points(
        self, max_points: int | None = None, rng: Any = None, *, min_weight: float = 1.0
    ) -> np.ndarray:
        """(N, 3) world points where the TSDF changes sign between neighbouring voxels.

        Both voxels must have been seen >= min_weight times; each point is interpolated linearly
        along their edge (the vertices marching cubes would place). Deterministic order;
        `max_points` keeps a random subset (rng: a Generator or a seed).
        """
        _check_min_weight(min_weight)
        keys, values = self._active_blocks(("tsdf", "weight"))
        if len(keys) == 0:
            return np.zeros((0, 3))
        tsdf = values["tsdf"][..., 0]
        seen = values["weight"][..., 0] >= min_weight
        codes = _block_codes(keys)
        r = self.block_resolution
        parts = []
        for axis in range(3):
            # Voxel arrays are indexed (block, z, y, x): world axis x is array axis 3.
            array_axis = 3 - axis
            step = np.zeros(3, np.int64)
            step[axis] = 1
            # Each block is extended by the first voxel slab of its +axis neighbour, if any.
            neighbour_codes = _block_codes(keys + step)
            neighbour = np.minimum(np.searchsorted(codes, neighbour_codes), len(codes) - 1)
            has_neighbour = (codes[neighbour] == neighbour_codes).reshape(-1, 1, 1, 1)
            slab_tsdf = np.take(tsdf, [0], axis=array_axis)[neighbour]
            slab_seen = np.take(seen, [0], axis=array_axis)[neighbour] & has_neighbour
            tsdf_ext = np.concatenate([tsdf, slab_tsdf], axis=array_axis)
            seen_ext = np.concatenate([seen, slab_seen], axis=array_axis)
            low, high = [slice(None)] * 4, [slice(None)] * 4
            low[array_axis], high[array_axis] = slice(0, r), slice(1, r + 1)
            t0, t1 = tsdf_ext[tuple(low)], tsdf_ext[tuple(high)]
            # The sign test of marching cubes (0 counts as outside): Open3D's point extraction
            # tests t0 * t1 < 0 and so misses a surface that runs exactly through voxels.
            crossing = seen_ext[tuple(low)] & seen_ext[tuple(high)] & ((t0 < 0) != (t1 < 0))
            block, z, y, x = np.nonzero(crossing)
            voxels = np.stack([x, y, z], axis=1) + keys[block] * r
            points = voxels.astype(np.float64)
            t0, t1 = t0[block, z, y, x], t1[block, z, y, x]
            points[:, axis] += t0 / (t0 - t1)
            parts.append(points)
        points = np.concatenate(parts) * self.voxel_m
        if max_points is not None and len(points) > max_points:
            keep = np.random.default_rng(rng).choice(len(points), int(max_points), replace=False)
            points = points[np.sort(keep)]
        return points

    def mesh(self, *, min_weight: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Marching cubes: vertices (V, 3) float64 world, faces (F, 3) int32, colours (V, 3) uint8.

        Colours are None for a geometry-only volume. Arrays are in a canonical order.
        """
        _check_min_weight(min_weight)
        no_colors = np.zeros((0, 3), np.uint8) if self.with_color else None
        if self.is_empty:
            return np.zeros((0, 3)), np.zeros((0, 3), np.int32), no_colors
        try:
            mesh = self._grid.extract_triangle_mesh(float(min_weight) - 0.5)
        except RuntimeError as error:
            # Open3D raises when a geometry-only grid yields no triangle (blocks without a
            # surface it meshes; a few voxels with a sign change can still give none).
            if "has shape {0}" in str(error):
                return np.zeros((0, 3)), np.zeros((0, 3), np.int32), no_colors
            raise
        if "positions" not in mesh.vertex or "indices" not in mesh.triangle:
            return np.zeros((0, 3)), np.zeros((0, 3), np.int32), no_colors
        vertices = mesh.vertex.positions.cpu().numpy().astype(np.float64)
        faces = mesh.triangle.indices.cpu().numpy().astype(np.int64)
        colors = None
        if self.with_color:
            # Open3D hands colours back in [0, 1].
            colors01 = mesh.vertex.colors.cpu().numpy()
            colors = np.clip(np.round(colors01 * 255.0), 0, 255).astype(np.uint8)
        return _canonical_mesh(vertices, faces, colors)

    # -- size -----------------------------------------------------------------------------------

    def block_count(self) -> int:
        """Active (allocated and in use) voxel blocks."""
        return int(self._grid.hashmap().size())

    @property
    def is_empty(self) -> bool:
        return self.block_count() == 0

    def bytes_per_block(self) -> int:
        """Key plus voxel values of one block."""
        per_voxel = 4 + 4 + (12 if self.with_color else 0)  # tsdf, weight, RGB as float32
        return 3 * 4 + per_voxel * self.block_resolution**3

    def memory_bytes(self) -> int:
        """Bytes of the block buffers Open3D holds: its capacity (>= block_count) x block size.

        The hash table's own bookkeeping (a few dozen bytes per block) is not counted.
        """
        return int(self._grid.hashmap().capacity()) * self.bytes_per_block()

    # -- checkpoints ----------------------------------------------------------------------------

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Settings and active blocks (sorted by key) as arrays, for np.savez; see from_arrays."""
        r = self.block_resolution
        arrays: dict[str, np.ndarray] = {
            "version": np.array(CHECKPOINT_VERSION),
            "voxel_m": np.array(self.voxel_m),
            "truncation_voxels": np.array(self.truncation_voxels),
            "block_resolution": np.array(r),
            "with_color": np.array(self.with_color),
            "depth_range_m": np.array(self.depth_range_m),
            # So that a restored volume grows when the original would have.
            "capacity": np.array(self._grid.hashmap().capacity()),
        }
        keys, values = self._active_blocks(self._names)
        arrays["block_keys"] = keys.astype(np.int32)
        arrays.update(values)
        return arrays

    def _active_blocks(self, names: tuple[str, ...] | list[str]):
        """Keys (M, 3) int64 sorted by _block_codes and {name: (M, r, r, r, C) float32 copies}."""
        r = self.block_resolution
        hashmap = self._grid.hashmap()
        if hashmap.size() == 0:
            empty = {n: np.zeros((0, r, r, r, 3 if n == "color" else 1), np.float32) for n in names}
            return np.zeros((0, 3), np.int64), empty
        # Gathered in numpy from zero-copy views: Open3D's own tensor indexing took ~1.7 ms here.
        buffer_indices = hashmap.active_buf_indices().cpu().numpy().astype(np.int64)
        keys = hashmap.key_tensor().cpu().numpy()[buffer_indices].astype(np.int64)
        order = np.argsort(_block_codes(keys))
        buffer_indices = buffer_indices[order]
        values = {n: self._grid.attribute(n).cpu().numpy()[buffer_indices] for n in names}
        return keys[order], values

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], *, device: str = "CPU:0") -> TsdfVolume:
        """The volume that to_arrays saved, voxel for voxel."""
        try:
            version = int(arrays["version"])
            settings = {
                "voxel_m": float(arrays["voxel_m"]),
                "truncation_voxels": float(arrays["truncation_voxels"]),
                "block_resolution": int(arrays["block_resolution"]),
                "with_color": bool(arrays["with_color"]),
                "depth_range_m": tuple(np.asarray(arrays["depth_range_m"], float).tolist()),
            }
            keys = np.asarray(arrays["block_keys"], dtype=np.int32)
            names = ["tsdf", "weight"] + (["color"] if settings["with_color"] else [])
            values = [np.asarray(arrays[name], dtype=np.float32) for name in names]
            capacity = int(arrays["capacity"]) if "capacity" in arrays else len(keys)
        except (KeyError, TypeError, ValueError) as error:
            raise _bad(f"not a TSDF volume checkpoint ({error!r})", "BAD_CHECKPOINT") from None
        if version != CHECKPOINT_VERSION:
            raise _bad(
                f"checkpoint version {version}, expected {CHECKPOINT_VERSION}", "BAD_CHECKPOINT"
            )
        r = settings["block_resolution"]
        n = len(keys)
        expected = [(n, r, r, r, 3 if name == "color" else 1) for name in names]
        if keys.shape != (n, 3) or [v.shape for v in values] != expected:
            raise _bad(
                f"checkpoint arrays disagree: keys {keys.shape}, values "
                f"{[v.shape for v in values]}, expected {expected}",
                "SIZE_MISMATCH",
            )
        volume = cls(**settings, initial_blocks=max(1, n, capacity), device=device)
        if n:
            volume._write_blocks(volume._grid, keys, dict(zip(names, values, strict=True)))
        return volume
