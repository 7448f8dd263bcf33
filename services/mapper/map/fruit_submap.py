"""One fruit of the panoptic map: its 3 mm TSDF, its observations and where it is in its life.

Life of a submap (management/lifecycle.py moves it):
  candidate -> tracking (confirmed by re-observation; gets its fruit id) -> frozen (not seen
  for G frames; queued for completion) -> completing -> completed / implausible / failed.
A candidate that is not confirmed in time is discarded. A frozen or completed fruit that is
seen again goes back to tracking, keeps its id and is completed again with everything it saw.
"""

from __future__ import annotations

import enum

import numpy as np

from fruitmap.completer.types import CompletionResult
from fruitmap.mapper.map.observations import ObservationRecord, keep_largest
from fruitmap.mapper.map.tsdf_volume import TsdfVolume


class FruitStatus(enum.Enum):
    CANDIDATE = "candidate"
    TRACKING = "tracking"
    FROZEN = "frozen"
    COMPLETING = "completing"
    COMPLETED = "completed"
    IMPLAUSIBLE = "implausible"
    FAILED = "failed"

    @property
    def is_done(self) -> bool:
        """No completion is pending or running for the current observations."""
        return self in (FruitStatus.COMPLETED, FruitStatus.IMPLAUSIBLE, FruitStatus.FAILED)


class FruitSubmap:
    """A fruit's volume and records; the map's lock guards every change."""

    def __init__(
        self,
        submap_id: int,
        species: str,
        volume: TsdfVolume,
        *,
        first_seen: int,
        max_observations: int,
        groundtruth_id: int | None = None,
    ):
        self.submap_id = submap_id
        self.species = species
        self.volume = volume
        self.fruit_id: int | None = None  # given on confirmation, fixed for the session
        self.status = FruitStatus.CANDIDATE
        self.status_message = ""
        self.first_seen = first_seen  # mapper frame counts (frames integrated so far)
        self.last_seen = first_seen
        self.sightings = 0  # frames integrated into the volume
        self.observations: list[ObservationRecord] = []
        self.max_observations = max_observations
        # (frame index, label) of every detection integrated here, for evaluation.
        self.associations: list[tuple[int, int]] = []
        # Each freeze starts a new generation; a completion of an older one is stale.
        self.generation = 0
        self.result: CompletionResult | None = None
        self.result_generation = -1
        self.groundtruth_id = groundtruth_id  # the true fruit id, with the ground-truth tracker
        self._surface: np.ndarray | None = None

    def integrate(
        self,
        depth_m: np.ndarray,
        K: np.ndarray,
        T_world_camera: np.ndarray,
        record: ObservationRecord,
        label: int,
        frame_count: int,
    ) -> None:
        """Fuse the fruit's masked depth crop and remember the frame."""
        self.volume.integrate(depth_m, K, T_world_camera)
        self._surface = None
        self.sightings += 1
        self.last_seen = frame_count
        self.associations.append((record.frame_index, label))
        self.observations.append(record)
        if len(self.observations) > self.max_observations:
            self.observations = keep_largest(self.observations, self.max_observations)

    def surface(self) -> np.ndarray:
        """(N, 3) world points of the submap's surface (cached until the next integration)."""
        if self._surface is None:
            self._surface = self.volume.surface_points()
        return self._surface

    def completion_points(self, spacing_m: float) -> np.ndarray:
        """The surface at about `spacing_m` between points, what the completer expects (its
        clean-up is tuned to a 3 mm submap): the surface points of a submap that fine, or
        points sampled on the marching-cubes mesh of a coarser one (a 1 cm map's 1 cm points
        are too sparse for its 1 cm clustering)."""
        if self.volume.voxel_m <= spacing_m * 1.01:
            return self.surface()
        import trimesh

        vertices, faces, _ = self.volume.mesh()
        if len(faces) == 0:
            return self.surface()  # no mesh: what points there are
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        count = max(1, int(mesh.area / spacing_m**2))
        points, _ = trimesh.sample.sample_surface(mesh, count, seed=self.submap_id)
        return np.asarray(points, dtype=np.float64)

    def centre(self) -> np.ndarray | None:
        surface = self.surface()
        if len(surface) == 0:
            return None
        return 0.5 * (surface.min(axis=0) + surface.max(axis=0))

    def radius(self) -> float:
        surface = self.surface()
        if len(surface) == 0:
            return 0.0
        return float(0.5 * np.linalg.norm(surface.max(axis=0) - surface.min(axis=0)))

    @property
    def is_confirmed(self) -> bool:
        return self.fruit_id is not None
