"""The harness the completer benchmark and the studies share: cases, wire format, scores.

- `wire_cases`: the benchmark's partial-fruit cases (fruitmap.evaluation.partial_fruit_cases),
  each input as a client sends it (float32 points, millimetre depth PNGs), so that in-process
  and gRPC completions see exactly the same input;
- `VARIANTS`: the benchmark's parameter variants (the full method, the paper's sampling, the
  paper's Table IV ablations), as typed partial overrides;
- `score`: a result against its case's true shape and pose, with the metrics of
  fruitmap.evaluation.metrics.

A study under studies/ builds on these three and adds only what it measures.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from fruitmap.completer.parameters import PRESETS, CompletionParams
from fruitmap.completer.types import CompletionInput, CompletionResult
from fruitmap.evaluation.partial_fruit_cases import PartialFruitCase, partial_fruit_cases

# name -> overrides: the full method, the paper's exact sampling and latent weight, and the
# paper's Table IV rows (points only: no rendering terms; each term removed in turn).
VARIANTS: dict[str, CompletionParams] = {
    "full": CompletionParams(),
    "paper": PRESETS["paper"],
    "points_only": CompletionParams(use_depth_term=False, use_mask_term=False),
    "no_depth": CompletionParams(use_depth_term=False),
    "no_mask": CompletionParams(use_mask_term=False),
    "no_surface": CompletionParams(use_surface_term=False),
    "no_latent": CompletionParams(use_latent_term=False),
}


def as_sent(inp: CompletionInput) -> CompletionInput:
    """`inp` as a server decodes it from a client's request: through the wire format and back."""
    from fruitmap.completer.request_codec import input_from_request, request_from_input

    return input_from_request(request_from_input(inp))


def wire_cases(*args, **kwargs) -> list[PartialFruitCase]:
    """`partial_fruit_cases(*args, **kwargs)` (species, count, first case, given shapes), each
    input as a client sends it."""
    cases = partial_fruit_cases(*args, **kwargs)
    for case in cases:
        case.inp = as_sent(case.inp)
    return cases


def with_params(inp: CompletionInput, params: CompletionParams) -> CompletionInput:
    """`inp` with the overrides of `params` set on top of its own."""
    return dataclasses.replace(inp, params=inp.params.updated(**params.overrides()))


@dataclass(frozen=True)
class Score:
    """A completion against its case's truth (metrics: docs/metrics.md)."""

    chamfer_mm: float
    fscore: float
    precision: float
    recall: float
    rotation_error_deg: float
    translation_error_mm: float
    scale: float
    iterations: int
    status: str
    observed_fraction: float
    contradicted_fraction: float
    points_contradicted_fraction: float
    # The completion's pose spread (fruitmap.completer.pose_spread); NaN / None without one.
    axis_spread_deg: float = float("nan")
    axis_determined: bool | None = None


def score(case: PartialFruitCase, result: CompletionResult) -> Score:
    """`result` scored against `case`'s true mesh and pose; the mesh must not be empty."""
    from fruitmap.evaluation.metrics import (
        rotation_error_deg,
        shape_metrics,
        translation_error_mm,
    )

    if len(result.faces) == 0:
        raise ValueError("an empty mesh has no score")
    shape = shape_metrics((result.vertices_world, result.faces), case.mesh_world)
    spread = result.pose_spread
    return Score(
        chamfer_mm=shape["chamfer_mm"],
        fscore=shape["fscore"],
        precision=shape["precision"],
        recall=shape["recall"],
        rotation_error_deg=rotation_error_deg(result.T_world_object, case.T_world_object),
        translation_error_mm=translation_error_mm(result.T_world_object, case.T_world_object),
        scale=float(result.scale),
        iterations=int(result.iterations),
        status=result.status.value,
        observed_fraction=float(result.observed_fraction),
        contradicted_fraction=float(result.contradicted_fraction),
        points_contradicted_fraction=float(result.points_contradicted_fraction),
        axis_spread_deg=float("nan") if spread is None else float(spread.axis_spread_deg),
        axis_determined=None if spread is None else bool(spread.axis_determined),
    )
