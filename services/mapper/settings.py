"""Every parameter of the panoptic map, with its range and why it has its default.

One typed model is the single source: the mapper reads it, `fruitmap run --map-param NAME=VALUE`
sets it, docs/mapper.md lists it. Defaults are the paper's and Panoptic Multi-TSDFs' (design
brief Sec. 3) unless a comment says otherwise.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from fruitmap.errors import InvalidArgumentError


class MapSettings(BaseModel):
    """The panoptic map of one session: volumes, tracking, lifecycle, hand-off."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # Volumes (paper Sec. III-A: 1 cm background, 3 mm fruits).
    background_voxel_m: float = Field(0.01, gt=0.001, le=0.1, description="background voxel")
    fruit_voxel_m: float = Field(0.003, ge=0.001, le=0.02, description="fruit submap voxel")
    truncation_voxels: float = Field(3.0, ge=1.0, le=10.0, description="TSDF truncation")
    # The brief says 0.4 m (the sweet pepper fork's); strawberry rows are seen from 0.30-0.47 m,
    # and at 0.4 m two of five synthetic strawberry rows got 0 and 2 submaps (docs/mapper.md).
    min_depth_m: float = Field(0.25, ge=0.0, description="nearer depth is no measurement")
    max_depth_m: float = Field(1.3, gt=0.0, le=20.0, description="farther depth is no measurement")
    # Tracking (Panoptic Multi-TSDFs: IoU >= 0.15, depth within 3 voxels, greedy, same class).
    min_iou: float = Field(0.15, gt=0.0, le=1.0, description="rendered vs detected mask IoU")
    depth_tolerance_voxels: float = Field(
        3.0, gt=0.0, le=50.0, description="median rendered vs measured depth, fruit voxels"
    )
    # Second stage for what the projective test left unmatched: a detection joins a submap
    # whose surface is within this fraction of the species' largest height (median distance of
    # its points) if both still fit in one fruit; 0 = off (tracking/projective_iou.py).
    proximity_fraction: float = Field(
        0.4, ge=0.0, le=1.0, description="3D re-association reach, of the largest fruit height"
    )
    # A fruit's submap takes its mask eroded by a pixel and only the depths within this many
    # species radius bounds of the mask's median (map/fruit_pixels.py); 0 = every mask pixel.
    fruit_depth_band: float = Field(
        0.75, ge=0.0, le=10.0, description="depth band of a fruit's pixels, radius bounds"
    )
    # A new submap only for a mask this large (brief: 400-800 px): a fruit's first sighting at
    # the image border or behind a leaf is a sliver, and slivers are what false positives are.
    min_new_fruit_pixels: int = Field(400, ge=1, description="smallest mask that starts a submap")
    # A candidate becomes a fruit when it is matched in this many frames (its first included)
    # within `confirm_window_frames`; else it is discarded with what it integrated.
    confirm_observations: int = Field(3, ge=1, le=100, description="sightings that confirm")
    confirm_window_frames: int = Field(6, ge=1, le=1000, description="frames to confirm in")
    # Lifecycle (paper: frozen after G missed frames; Panoptic Multi-TSDFs: 10).
    freeze_after_missed_frames: int = Field(10, ge=1, le=10_000, description="G of the paper")
    # Hand-off to the completer (paper: |P_S| = 2000 points; the completer samples them).
    max_points: int = Field(20_000, ge=10, le=200_000, description="surface points sent")
    views: int = Field(5, ge=0, le=32, description="views sent with a frozen fruit")
    # Views are chosen among the frames with the largest masks: this many times `views` of them.
    view_pool_factor: int = Field(3, ge=1, le=20, description="candidate pool per view")
    min_view_pixels: int = Field(50, ge=1, description="smallest mask usable as a view")
    # Observation records kept per fruit (a crop of depth and mask each, ~0.1 MB): the
    # smallest masks are dropped beyond it. A fruit passing at 15 Hz is seen in 20-60 frames.
    max_observations: int = Field(60, ge=1, le=10_000, description="records kept per fruit")

    @model_validator(mode="after")
    def _depth_range(self) -> MapSettings:
        if not self.min_depth_m < self.max_depth_m:
            raise ValueError("min_depth_m must be below max_depth_m")
        if self.views > self.max_observations:
            raise ValueError("views cannot exceed max_observations")
        return self

    @property
    def depth_range_m(self) -> tuple[float, float]:
        return (self.min_depth_m, self.max_depth_m)


def settings_table() -> str:
    """The markdown table of every setting (docs/mapper.md holds it; a test compares)."""
    rows = ["| setting | default | range | what |", "|---|---|---|---|"]
    for name, info in MapSettings.model_fields.items():
        bounds = []
        for item in info.metadata:
            for attribute, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
                value = getattr(item, attribute, None)
                if value is not None:
                    bounds.append(f"{sign} {value}")
        rows.append(f"| `{name}` | {info.default} | {', '.join(bounds)} | {info.description} |")
    return "\n".join(rows) + "\n"


def map_settings(**values: Any) -> MapSettings:
    """MapSettings from keyword values (strings are parsed), or a typed error naming the field."""
    try:
        return MapSettings(**values)
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(part) for part in first["loc"]) or "settings"
        raise InvalidArgumentError(
            f"map setting {field}: {first['msg']}",
            reason="BAD_MAP_SETTING",
            metadata={"field": field},
        ) from None


def parse_map_params(pairs: list[str]) -> dict[str, str]:
    """`NAME=VALUE` strings (from `--map-param`) as a dict, names checked against MapSettings."""
    values = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or not name:
            raise InvalidArgumentError(f"--map-param {pair!r} is not NAME=VALUE", reason="BAD_ARG")
        if name not in MapSettings.model_fields:
            known = ", ".join(sorted(MapSettings.model_fields))
            raise InvalidArgumentError(
                f"unknown map parameter {name!r}; known: {known}", reason="BAD_ARG"
            )
        values[name] = value
    return values
