"""Every completion parameter, defined once: type, default, accepted range and meaning.

`CompletionParams` is the one model. An instance stands for "the defaults, with the fields it
was given set": `overrides()` returns those fields. That is how a request, a preset, a benchmark
variant and a species (`fruitmap.species`, `SpeciesInfo.completer_defaults`) each say only what
they change; `resolved_params` in the pipeline layers them (defaults < species < request).
The request codec, the CLI's `--param` and the parameter table of docs/completer.md are derived
from this model. A field is sent over gRPC when `CompletionParameters` (completer.proto) has a
field of the same name; the others can be set in-process only.

Defaults are the paper's (Sec. IV) or its reference implementation's unless the description
says otherwise; the decision records in docs/decisions/ say why ours differ.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from fruitmap.errors import InvalidArgumentError

_MAX_WEIGHT = 1e6
_MAX_UINT32 = 2**32 - 1


class CompletionParams(BaseModel):
    """Settings of one completion; unset fields take the species' value, then the default."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    # Loss weights, divided by each term's row count (paper Eqs. 1-5).
    surface_weight: float = Field(1.0, ge=0.0, le=_MAX_WEIGHT, description="w_s, surface term")
    depth_weight: float = Field(0.05, ge=0.0, le=_MAX_WEIGHT, description="w_d, depth term")
    mask_weight: float = Field(0.0002, ge=0.0, le=_MAX_WEIGHT, description="w_m, mask term")
    latent_weight: float = Field(
        0.0005,
        ge=0.0,
        le=_MAX_WEIGHT,
        description="w_r, latent regulariser; per species, since it depends on the prior's code "
        "scale (decision 010)",
    )
    max_iterations: int = Field(50, ge=1, le=1000, description="LM iteration cap")
    surface_points: int = Field(
        2000, ge=1, le=100_000, description="P_S, submap points in the surface term"
    )
    foreground_pixels: int = Field(
        100,
        ge=0,
        le=100_000,
        description="G_f, mask pixels per view (paper 300; decision 011)",
    )
    background_pixels: int = Field(
        100,
        ge=0,
        le=100_000,
        description="G_b, pixels per view around the mask (paper 300; decision 011)",
    )
    ray_samples: int = Field(
        16, ge=2, le=512, description="N, samples per ray (paper 30; decision 030)"
    )
    occlusion_threshold_m: float = Field(
        0.03, gt=0.0, le=1.0, description="d_o: a background pixel this far in front is dropped"
    )
    surface_noise_m: float = Field(
        0.001, gt=0.0, le=0.05, description="sigma of the occupancy o = 1 / (1 + exp(v / sigma))"
    )
    mesh_resolution_m: float = Field(
        0.002,
        ge=0.0005,
        le=0.02,
        description="marching-cubes step of the mesh; per species; finer is limited by "
        "meshing.MAX_GRID_NODES",
    )
    damping: float = Field(0.1, ge=0.0, le=_MAX_WEIGHT, description="initial LM damping lambda")
    seed: int = Field(0, ge=0, le=_MAX_UINT32, description="seed of the pixel and point draws")
    use_surface_term: bool = Field(True, description="surface term on (ablation switch)")
    use_depth_term: bool = Field(True, description="depth term on (ablation switch)")
    use_mask_term: bool = Field(True, description="mask term on (ablation switch)")
    use_latent_term: bool = Field(True, description="latent regulariser on (ablation switch)")
    # Robust weights (paper Eq. 14), from LM iteration `huber_start_iteration` on.
    surface_huber_m: float = Field(
        0.01,
        gt=0.0,
        le=1.0,
        description="Huber threshold of the surface term; per species (decision 013)",
    )
    depth_huber_m: float = Field(0.05, gt=0.0, le=10.0, description="Huber threshold, depth")
    huber_start_iteration: int = Field(
        2, ge=0, le=1000, description="LM iteration from which Huber weights apply"
    )
    rotation_hypotheses: int = Field(
        3,
        ge=1,
        le=64,
        description="starts ranked before the fit: upright and tilted ones (1 = upright only)",
    )
    hypothesis_iterations: int = Field(
        3,
        ge=0,
        le=1000,
        description="points-only LM iterations per hypothesis; per species (decision 011)",
    )
    hypothesis_tilt_deg: float = Field(
        30.0, ge=0.0, le=180.0, description="tilt of the tilted hypotheses and restarts"
    )
    background_padding_px: int = Field(
        20, ge=0, le=10_000, description="padding of the mask box where G_b pixels are drawn"
    )
    cluster_eps_m: float = Field(
        0.01, gt=0.0, le=1.0, description="DBSCAN radius of the point clean-up"
    )
    view_consistency: bool = Field(
        False,
        description="drop the points a view contradicts before the clean-up; per species "
        "(decision 014)",
    )
    relative_decrease_tolerance: float = Field(
        0.003,
        ge=0.0,
        le=0.5,
        description="LM stops when a step, or two linearisations in a row, gain less than "
        "this fraction; per species (decision 011)",
    )
    restart_below_coverage: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="a fit observed below this fraction is refitted from restart_rotations "
        "starts (0 = never); per species (decision 012)",
    )
    restart_rotations: int = Field(5, ge=1, le=64, description="starts of those refits")
    spread_below_coverage: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="a fit observed below this fraction is also fitted from the restart "
        "rotations to measure the pose spread; the first fit is kept (0 = never; decision 027)",
    )
    max_axis_spread_deg: float = Field(
        30.0,
        ge=0.0,
        le=180.0,
        description="equally good fits whose axes are further apart leave the axis "
        "undetermined (decision 027)",
    )
    max_contradicted_excess: float = Field(
        0.15,
        ge=0.0,
        le=1.0,
        description="IMPLAUSIBLE when the views rule out this much more of the mesh than of "
        "the points (1 = never; decision 016)",
    )

    def overrides(self) -> dict[str, Any]:
        """The fields this instance was given (a request's, a preset's, a species' settings)."""
        return self.model_dump(exclude_unset=True)

    def updated(self, **changes: Any) -> CompletionParams:
        """This instance's settings with `changes` set on top, validated."""
        return type(self)(**{**self.overrides(), **changes})


# Named sets of overrides. "paper": the paper's Sec. IV sampling and latent weight.
PRESETS: dict[str, CompletionParams] = {
    "default": CompletionParams(),
    "paper": CompletionParams(
        foreground_pixels=300, background_pixels=300, ray_samples=30, latent_weight=0.0005
    ),
}


def parameter_type(name: str) -> type:
    """float, int or bool: the type of parameter `name`."""
    return CompletionParams.model_fields[name].annotation  # type: ignore[return-value]


def _bounds(name: str) -> tuple[float | None, bool, float | None]:
    """(low, low inclusive, high) of parameter `name`; None where unbounded (booleans)."""
    low, inclusive, high = None, True, None
    for constraint in CompletionParams.model_fields[name].metadata:
        if getattr(constraint, "ge", None) is not None:
            low = constraint.ge
        if getattr(constraint, "gt", None) is not None:
            low, inclusive = constraint.gt, False
        if getattr(constraint, "le", None) is not None:
            high = constraint.le
    return low, inclusive, high


def range_text(name: str, *, compact: bool = False) -> str:
    """The accepted range of parameter `name`, e.g. "(0.0, 1.0]" ("(0, 1]" compact); "" for a
    boolean."""
    low, inclusive, high = _bounds(name)
    if low is None:
        return ""
    if compact:
        low, high = f"{low:g}", f"{high:g}"
    elif parameter_type(name) is float:
        low, high = float(low), float(high)
    return f"{'[' if inclusive else '('}{low}, {high}]"


def checked_params(
    values: Mapping[str, Any], *, field_prefix: str = "parameters"
) -> CompletionParams:
    """`CompletionParams(**values)`, or InvalidArgumentError BAD_PARAMETER naming the first
    field out of its range (`parameters.<name>` in the message and the error's metadata)."""
    for name, value in values.items():
        if name not in CompletionParams.model_fields:
            raise _bad(f"{field_prefix}.{name}: no such parameter", f"{field_prefix}.{name}")
        low, inclusive, high = _bounds(name)
        if low is None:
            continue
        below = value < low if inclusive else value <= low
        if (isinstance(value, float) and not math.isfinite(value)) or below or value > high:
            raise _bad(
                f"{field_prefix}.{name}: {value} outside {range_text(name)}",
                f"{field_prefix}.{name}",
            )
    try:
        return CompletionParams(**values)
    except ValidationError as error:  # a wrong type: not a number, a float for an integer
        first = error.errors()[0]
        field = f"{field_prefix}.{first['loc'][0]}"
        raise _bad(f"{field}: {first['msg']}", field) from None


def _bad(message: str, field: str) -> InvalidArgumentError:
    return InvalidArgumentError(message, reason="BAD_PARAMETER", metadata={"field": field})


def markdown_table() -> str:
    """The parameter table of docs/completer.md (name, type, default, per-species values,
    range, whether the API carries it, meaning)."""
    from fruitmap.species import SPECIES
    from fruitmap.v1 import completer_pb2

    on_the_wire = completer_pb2.CompletionParameters.DESCRIPTOR.fields_by_name
    species = list(SPECIES)
    lines = [
        "| parameter | type | default | " + " | ".join(species) + " | range | API | meaning |",
        "|---" * (6 + len(species)) + "|",
    ]
    for name, info in CompletionParams.model_fields.items():
        per_species = [
            f"{value:g}" if isinstance(value, float) else str(value)
            for value in (SPECIES[s].completer_defaults.overrides().get(name, "") for s in species)
        ]
        default = info.default
        lines.append(
            f"| `{name}` | {parameter_type(name).__name__} "
            f"| {f'{default:g}' if isinstance(default, float) else default} | "
            + " | ".join(per_species)
            + f" | {range_text(name, compact=True)} | {'yes' if name in on_the_wire else 'no'} "
            f"| {info.description} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")
