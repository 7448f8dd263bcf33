"""The mapper of one session: frames in, a panoptic map and completed fruits out.

`Mapper.integrate(frame)` is the paper's Sec. III-A loop, one step per line:
validate -> detect -> track (associate detections with submaps) -> integrate the background
and each fruit's masked depth -> lifecycle (confirm, discard, freeze) -> queue frozen fruits
for completion. Completion runs on the queue's threads, so integrate never waits for it.
Domain code only: no gRPC here (the service wraps it).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fruitmap.completer.types import CompletionInput, CompletionParams, CompletionStatus
from fruitmap.map_resolution import FRUIT_VOXEL_M
from fruitmap.mapper.frame import MapperFrame, validate_frame
from fruitmap.mapper.management import lifecycle
from fruitmap.mapper.management.completion_queue import CompletionQueue, Job
from fruitmap.mapper.map.fruit_pixels import fruit_surface_pixels
from fruitmap.mapper.map.fruit_submap import FruitStatus, FruitSubmap
from fruitmap.mapper.map.observations import ObservationRecord, select_views
from fruitmap.mapper.map.panoptic_map import PanopticMap
from fruitmap.mapper.settings import MapSettings
from fruitmap.mapper.species_table import SpeciesTable
from fruitmap.mapper.tracking.association import ProjectiveTracking, Tracker
from fruitmap.mapper.tracking.detections import detections_in_frame
from fruitmap.mapper.tracking.projective_iou import ProjectiveIouTracker, TrackTarget
from fruitmap.view_crops import crop_view

# A grey background when a frame comes without colour (the background keeps colour).
NO_COLOR_GREY = 128
# A mask within this many pixels of the image border is cut by it (observations.py).
BORDER_PX = 2


@dataclass
class FrameReport:
    """What one integrated frame did to the map."""

    index: int
    # Segmenter label -> map fruit id (0: a candidate not confirmed yet, or not integrated).
    fruit_of_label: dict[int, int] = field(default_factory=dict)
    new_fruit_ids: list[int] = field(default_factory=list)
    frozen_fruit_ids: list[int] = field(default_factory=list)
    fruits_tracked: int = 0
    timings_s: dict[str, float] = field(default_factory=dict)


def make_tracker(
    settings: MapSettings, groundtruth_frame_labels=None, species: SpeciesTable | None = None
) -> Tracker:
    """The projective tracker (the largest fruit heights of `species`, default the shipped
    species), or the perfect one when the ground-truth labels are given."""
    if groundtruth_frame_labels is not None:
        from fruitmap.mapper.tracking.ground_truth import GroundTruthTracker

        return GroundTruthTracker(groundtruth_frame_labels)
    species = species or SpeciesTable.shipped()
    return ProjectiveTracking(
        ProjectiveIouTracker(
            min_iou=settings.min_iou,
            depth_tolerance_voxels=settings.depth_tolerance_voxels,
            max_fruit_height_m=species.max_fruit_height_m,
            proximity_fraction=settings.proximity_fraction,
        )
    )


class Mapper:
    def __init__(
        self,
        settings: MapSettings | None = None,
        *,
        completer=None,
        tracker: Tracker | None = None,
        completion_workers: int = 1,
        completion_params: CompletionParams | None = None,
        species: SpeciesTable | None = None,
    ):
        """`species`: the species this mapper knows (segmenter classes, largest heights,
        radius bounds); default the shipped ones (species_table.py)."""
        self.settings = settings or MapSettings()
        self.species = species or SpeciesTable.shipped()
        self.map = PanopticMap(self.settings)
        self._tracker = tracker or make_tracker(self.settings, species=self.species)
        self._completion_params = completion_params or CompletionParams()
        self._lock = threading.RLock()
        self.frames_integrated = 0
        self.last_frame_index: int | None = None
        self._listeners: list[Callable[[FruitSubmap], None]] = []
        self._queue = None
        if completer is not None:
            self._queue = CompletionQueue(
                completer, self._build_job, self._on_done, workers=completion_workers
            )

    # -- the frame loop ---------------------------------------------------------------------

    def integrate(self, frame: MapperFrame) -> FrameReport:
        """Fuses one frame; a frame that fails validation raises and changes nothing."""
        start = time.perf_counter()
        species_of_label = validate_frame(frame, self.species.class_species)
        detections = detections_in_frame(frame.instances, species_of_label)
        shape = frame.depth_m.shape
        t_validated = time.perf_counter()
        with self._lock:
            frame_count = self.frames_integrated + 1
            report = FrameReport(frame.index)
            targets = self._targets(frame.K, frame.T_world_camera, shape)
            association = self._tracker.associate(frame, detections, targets)
            by_label = {d.label: d for d in detections}
            t_associated = time.perf_counter()

            # Background: every pixel no instance claims (fruit masks, matched or not, and
            # the segmenter's false positives stay out of it).
            background_depth = np.where(frame.instances == 0, frame.depth_m, 0.0).astype(np.float32)
            color = frame.color
            if color is None:
                color = np.full((*shape, 3), NO_COLOR_GREY, np.uint8)
            self.map.background.integrate(background_depth, frame.K, frame.T_world_camera, color)
            t_background = time.perf_counter()

            for match in association.matches:
                submap = self.map.submaps[match.submap_id]
                lifecycle.reactivate(submap)
                self._integrate_fruit(submap, by_label[match.label], frame, frame_count)
                report.fruit_of_label[match.label] = submap.fruit_id or 0
            for detection, truth in association.unmatched:
                if detection.pixels < self.settings.min_new_fruit_pixels:
                    continue
                submap = self.map.new_submap(detection.species, frame_count, truth)
                self._integrate_fruit(submap, detection, frame, frame_count)
                report.fruit_of_label[detection.label] = 0
            t_fruits = time.perf_counter()

            events = lifecycle.tick(self.map, frame_count)
            self._after_events(events)
            self.frames_integrated = frame_count
            self.last_frame_index = frame.index
            for submap in events.confirmed:
                # Labels of this frame that went to a candidate now have their fruit id.
                for label in [lab for fi, lab in submap.associations if fi == frame.index]:
                    report.fruit_of_label[label] = submap.fruit_id
            report.new_fruit_ids = [s.fruit_id for s in events.confirmed]
            report.frozen_fruit_ids = [s.fruit_id for s in events.frozen]
            report.fruits_tracked = sum(
                1 for s in self.map.submaps.values() if s.status is FruitStatus.TRACKING
            )
        end = time.perf_counter()
        report.timings_s = {
            "validate": t_validated - start,
            "tracking": t_associated - t_validated,
            "background": t_background - t_associated,
            "fruits": t_fruits - t_background,
            "lifecycle": end - t_fruits,
            "total": end - start,
        }
        return report

    def _targets(self, K, T_world_camera, shape) -> list[TrackTarget]:
        if self._tracker.renders_targets:
            submaps = self.map.near_view(K, T_world_camera, shape)
        else:
            submaps = list(self.map.submaps.values())
        return [
            TrackTarget(
                s.submap_id,
                s.species,
                s.surface(),
                self.settings.fruit_voxel_m,
                groundtruth_id=s.groundtruth_id,
            )
            for s in submaps
        ]

    def _integrate_fruit(self, submap: FruitSubmap, detection, frame, frame_count: int) -> None:
        view = crop_view(frame.K, frame.T_world_camera, frame.depth_m, detection.mask)
        surface = view.mask
        if self.settings.fruit_depth_band > 0:
            band_m = self.settings.fruit_depth_band * self.species.radius_bound_m(submap.species)
            surface = fruit_surface_pixels(view.mask, view.depth_m, band_m)
        masked = np.where(surface, view.depth_m, 0.0).astype(np.float32)
        x0, y0, x1, y1 = detection.box
        height, width = frame.depth_m.shape
        cut = (
            x0 <= BORDER_PX
            or y0 <= BORDER_PX
            or x1 >= width - BORDER_PX
            or y1 >= height - BORDER_PX
        )
        record = ObservationRecord(frame.index, view, detection.pixels, cut)
        submap.integrate(masked, view.K, frame.T_world_camera, record, detection.label, frame_count)

    def _after_events(self, events: lifecycle.LifecycleEvents) -> None:
        for submap in events.frozen:
            if self._queue is not None:
                self._queue.submit(submap.submap_id)
            self._notify(submap)
        for submap in events.confirmed:
            self._notify(submap)

    # -- completion ---------------------------------------------------------------------------

    def completion_input(self, submap: FruitSubmap) -> CompletionInput:
        """What a CompleteRequest for this fruit carries: surface points and the best views."""
        points = submap.completion_points(FRUIT_VOXEL_M)
        if len(points) > self.settings.max_points:
            rng = np.random.default_rng(submap.submap_id)
            points = points[np.sort(rng.choice(len(points), self.settings.max_points, False))]
        centre = submap.centre()
        records = select_views(
            submap.observations,
            centre if centre is not None else np.zeros(3),
            self.settings.views,
            pool_factor=self.settings.view_pool_factor,
            min_pixels=self.settings.min_view_pixels,
        )
        return CompletionInput(
            submap.species, points, [r.view for r in records], self._completion_params
        )

    def _build_job(self, submap_id: int) -> Job | None:
        with self._lock:
            submap = self.map.submaps.get(submap_id)
            # COMPLETING too: a retry after a completer was unreachable.
            if submap is None or submap.status not in (FruitStatus.FROZEN, FruitStatus.COMPLETING):
                return None  # tracked again (it will be frozen and queued again) or gone
            try:
                inp = self.completion_input(submap)
            except Exception as error:  # e.g. a submap without any surface
                submap.status = FruitStatus.FAILED
                submap.status_message = f"no completion request: {error!r}"[:1000]
                inp = None
            else:
                submap.status = FruitStatus.COMPLETING
                submap.status_message = "completing"
        self._notify(submap)
        return None if inp is None else Job(submap_id, submap.generation, inp)

    def _on_done(self, job: Job, result, error) -> None:
        with self._lock:
            submap = self.map.submaps.get(job.submap_id)
            if submap is None or submap.generation != job.generation:
                return  # the fruit was seen again meanwhile: this result is stale
            if error is not None:
                submap.status = FruitStatus.FAILED
                submap.status_message = f"{error.reason}: {error.message}"[:1000]
            else:
                submap.result = result
                submap.result_generation = job.generation
                implausible = result.status is CompletionStatus.IMPLAUSIBLE
                submap.status = FruitStatus.IMPLAUSIBLE if implausible else FruitStatus.COMPLETED
                submap.status_message = result.status_message
        self._notify(submap)

    # -- session end, queries -----------------------------------------------------------------

    def close(self, *, wait: bool = True, timeout_s: float | None = None) -> bool:
        """Freezes every remaining fruit and queues it; with `wait`, returns once all are done
        (False if `timeout_s` passed first)."""
        with self._lock:
            events = lifecycle.freeze_all(self.map)
            self._after_events(events)
        if self._queue is None or not wait:
            return True
        return self._queue.wait_idle(timeout_s)

    def requeue_pending(self) -> int:
        """Queues every fruit that is frozen or was being completed (after a restore)."""
        with self._lock:
            pending = [
                s
                for s in self.map.submaps.values()
                if s.status in (FruitStatus.FROZEN, FruitStatus.COMPLETING)
            ]
            for submap in pending:
                submap.status = FruitStatus.FROZEN
                if self._queue is not None:
                    self._queue.submit(submap.submap_id)
        return len(pending)

    def locked(self):
        """The map's lock, for a consistent read of several fruits (e.g. a checkpoint)."""
        return self._lock

    def shutdown(self) -> None:
        """Stops the completion workers (after their current fruit)."""
        if self._queue is not None:
            self._queue.close()

    @property
    def has_completer(self) -> bool:
        return self._queue is not None

    @property
    def pending_completions(self) -> int:
        return 0 if self._queue is None else self._queue.pending

    @property
    def running_completions(self) -> int:
        return 0 if self._queue is None else self._queue.running

    @property
    def requeued_completions(self) -> int:
        """Completions put back after a transient failure, since this mapper was made."""
        return 0 if self._queue is None else self._queue.requeued

    def fruits(self) -> list[FruitSubmap]:
        with self._lock:
            return self.map.fruits()

    def add_listener(self, listener: Callable[[FruitSubmap], None]) -> None:
        """Called (on the ingest or a completion thread) whenever a fruit's status changes."""
        self._listeners.append(listener)

    def _notify(self, submap: FruitSubmap) -> None:
        if submap.is_confirmed:
            for listener in self._listeners:
                listener(submap)
