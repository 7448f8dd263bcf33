"""The panoptic map of one session: a coloured 1 cm background and a 3 mm submap per fruit.

Paper Sec. III-A after Panoptic Multi-TSDFs: the background ("stuff") at a coarse voxel, each
fruit ("thing") in its own fine submap, so that fruits are reconstructed at 3 mm while the row
costs what a 1 cm map costs. Submap ids are internal (candidates have them too); fruit ids are
given on confirmation, in order, and never reused.
"""

from __future__ import annotations

import numpy as np

from fruitmap.geometry.camera import project
from fruitmap.mapper.map.fruit_submap import FruitStatus, FruitSubmap
from fruitmap.mapper.map.tsdf_volume import TsdfVolume
from fruitmap.mapper.settings import MapSettings

# The background of a row grows by ~800 blocks per metre (studies/mapper_tsdf_costs.py): start
# with room for a few metres so that early frames do not pay for growing.
BACKGROUND_INITIAL_BLOCKS = 4096


class PanopticMap:
    def __init__(self, settings: MapSettings):
        self.settings = settings
        self.background = TsdfVolume(
            voxel_m=settings.background_voxel_m,
            truncation_voxels=settings.truncation_voxels,
            with_color=True,
            initial_blocks=BACKGROUND_INITIAL_BLOCKS,
            depth_range_m=settings.depth_range_m,
        )
        self.submaps: dict[int, FruitSubmap] = {}
        self._by_fruit_id: dict[int, FruitSubmap] = {}
        self._next_submap_id = 1
        self._next_fruit_id = 1
        self.discarded_candidates = 0

    def new_submap(
        self, species: str, first_seen: int, groundtruth_id: int | None = None
    ) -> FruitSubmap:
        volume = TsdfVolume(
            voxel_m=self.settings.fruit_voxel_m,
            truncation_voxels=self.settings.truncation_voxels,
            with_color=False,
            depth_range_m=self.settings.depth_range_m,
        )
        submap = FruitSubmap(
            self._next_submap_id,
            species,
            volume,
            first_seen=first_seen,
            max_observations=self.settings.max_observations,
            groundtruth_id=groundtruth_id,
        )
        self.submaps[submap.submap_id] = submap
        self._next_submap_id += 1
        return submap

    def confirm(self, submap: FruitSubmap) -> int:
        submap.fruit_id = self._next_fruit_id
        submap.status = FruitStatus.TRACKING
        self._by_fruit_id[submap.fruit_id] = submap
        self._next_fruit_id += 1
        return submap.fruit_id

    def discard(self, submap: FruitSubmap) -> None:
        del self.submaps[submap.submap_id]
        self.discarded_candidates += 1

    def fruits(self) -> list[FruitSubmap]:
        """Confirmed fruits, by fruit id."""
        return [self._by_fruit_id[i] for i in sorted(self._by_fruit_id)]

    def fruit(self, fruit_id: int) -> FruitSubmap | None:
        return self._by_fruit_id.get(fruit_id)

    def near_view(self, K: np.ndarray, T_world_camera: np.ndarray, shape: tuple[int, int]):
        """Submaps whose bounding sphere may project into the image (cheap frustum test)."""
        submaps = [s for s in self.submaps.values() if s.centre() is not None]
        if not submaps:
            return []
        centres = np.array([s.centre() for s in submaps])
        radii = np.array([s.radius() for s in submaps])
        T_camera_world = np.linalg.inv(T_world_camera)
        uv, z = project(K, T_camera_world, centres)
        height, width = shape
        margin_px = K[0, 0] * radii / np.maximum(z, 1e-3)
        inside = (
            (z + radii > self.settings.min_depth_m * 0.5)
            & (z - radii < self.settings.max_depth_m)
            & (uv[:, 0] > -margin_px)
            & (uv[:, 0] < width + margin_px)
            & (uv[:, 1] > -margin_px)
            & (uv[:, 1] < height + margin_px)
        )
        return [s for s, keep in zip(submaps, inside, strict=True) if keep]
