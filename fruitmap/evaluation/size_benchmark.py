"""`fruitmap bench size`: a fruit's equatorial diameter from partial views, against the truth.

Each case is a partially seen fruit of `fruitmap.evaluation.partial_fruit_cases` (leaves in
front, the synthetic sequences' depth noise, segmenter-like masks), made with 1 or 5 views and
its unoccluded share (how much of the fruit's visible side the leaves leave in view) spread over
30-90 %. The true shape is a held-out one: a procedural fruit of a scene seed (never a training
seed) or a scan the prior was not trained on (`fruitmap prior loo`).

Three estimates of the equatorial diameter (fruitmap.geometry.fruit_size: the widest caliper
reading across +z) are compared with the true mesh's, measured about its true axis:
- **completion**: the completed mesh's size (`CompletionResult.size`), about the fitted axis;
- **sphere**: twice the radius of the least-squares sphere through the fruit's points (the
  algebraic fit |p|^2 = 2 c.p + d), a common estimate from a partial point cloud. It is given
  a fair chance: only points within the species' radius bound of the points' median are used
  (the mapper-like points carry some leaf and background depth from dilated masks, and one
  such point moves an unweighted sphere by centimetres), then refitted without the points
  whose distance from the sphere is beyond 3 robust standard deviations;
- **mask**: per view, the mask's horizontal extent in pixels x the median depth of its pixels /
  f_x, the median over the views; the usual image-based estimate. Its depth is the near
  surface's, in front of the silhouette's, so it reads small even on an unoccluded round fruit
  (a 70 mm sphere 0.55 m away: 66 mm), before the leaves cut the mask.

Every estimate's error is averaged over the same cases: those the completion did not fail
(failures are counted apart), so the columns compare like with like.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import trimesh

VIEW_COUNTS = (1, 5)
# Bins of the unoccluded share for the tables (lower edge inclusive).
UNOCCLUDED_BINS = ((0.0, 0.5), (0.5, 0.7), (0.7, 1.01))


@dataclass
class SizeCase:
    """One case's diameters in mm (NaN where an estimate has none)."""

    name: str
    species: str
    shape_source: str
    views: int
    views_used: int
    visibility: float  # share of the surface some view sees
    unoccluded: float
    true_diameter_mm: float
    completion_mm: float
    sphere_mm: float
    mask_mm: float
    status: str
    completion_s: float
    # The completion's diameter range over its restarted fits (FruitSize.diameter_range); NaN
    # where it made one fit only.
    range_min_mm: float = float("nan")
    range_max_mm: float = float("nan")

    def truth_in_range(self) -> bool | None:
        """Whether the true diameter lies in the reported range (None: no range)."""
        if not (np.isfinite(self.range_min_mm) and np.isfinite(self.range_max_mm)):
            return None
        return self.range_min_mm <= self.true_diameter_mm <= self.range_max_mm

    def error_mm(self, estimate: str) -> float:
        return abs(getattr(self, f"{estimate}_mm") - self.true_diameter_mm)


ESTIMATES = ("completion", "sphere", "mask")


def least_squares_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre, radius) of the algebraic least-squares sphere through `points` (N >= 4, 3):
    solve |p|^2 = 2 c.p + d for c and d, r^2 = d + |c|^2 (radius NaN when degenerate)."""
    A = np.hstack([2.0 * points, np.ones((len(points), 1))])
    b = (points**2).sum(axis=1)
    solution, *_ = np.linalg.lstsq(A, b, rcond=None)
    centre, d = solution[:3], solution[3]
    radius_squared = d + centre @ centre
    return centre, float(np.sqrt(radius_squared)) if radius_squared > 0 else float("nan")


def sphere_diameter_m(points: np.ndarray, radius_bound_m: float) -> float:
    """The naive point estimate (module docstring); NaN for fewer than 4 usable points."""
    points = np.asarray(points, dtype=np.float64)
    points = points[np.linalg.norm(points - np.median(points, axis=0), axis=1) <= radius_bound_m]
    if len(points) < 4:
        return float("nan")
    centre, radius = least_squares_sphere(points)
    if not np.isfinite(radius):
        return float("nan")
    residual = np.abs(np.linalg.norm(points - centre, axis=1) - radius)
    spread = 1.4826 * np.median(residual)
    kept = points[residual <= max(3.0 * spread, 1e-3)]
    if len(kept) >= 4:
        centre, radius = least_squares_sphere(kept)
    return 2.0 * radius


def mask_diameter_m(views) -> float:
    """Median over the views of mask width (px) x median mask depth / f_x (NaN: no view)."""
    estimates = []
    for view in views:
        mask = np.asarray(view.mask, dtype=bool)
        depth = np.asarray(view.depth_m)[mask]
        depth = depth[depth > 0]
        columns = np.flatnonzero(mask.any(axis=0))
        if len(depth) == 0 or len(columns) == 0:
            continue
        width_px = float(columns[-1] - columns[0] + 1)
        estimates.append(width_px * float(np.median(depth)) / float(view.K[0, 0]))
    return float(np.median(estimates)) if estimates else float("nan")


def true_diameter_m(case) -> float:
    """The equatorial diameter of the case's true mesh about its true axis."""
    from fruitmap.geometry.fruit_size import equatorial_diameter

    return equatorial_diameter(np.asarray(case.mesh_world.vertices), case.T_world_object)


def size_cases(
    prior,
    count: int,
    *,
    views: int,
    shapes: Sequence[tuple[trimesh.Trimesh, str]] | None = None,
    first: int = 0,
    device: str = "cpu",
    progress: Callable[[str], None] | None = None,
) -> list[SizeCase]:
    """`count` cases of `prior.species` with `views` views each, completed in-process by
    `prior`; `shapes` ((object-frame mesh, name) pairs) replaces the procedural true shapes
    (case i has shape i mod len(shapes))."""
    from fruitmap.completer.pipeline import complete
    from fruitmap.errors import FittingError
    from fruitmap.evaluation.partial_fruit_cases import make_case

    radius_bound_m = prior.radius_bound_m
    rows = []
    for index in range(count):
        shape, source = (None, "procedural") if not shapes else shapes[index % len(shapes)]
        case = make_case(
            prior.species, index, count, first, shape, source, views=views, target="unoccluded"
        )
        started = time.perf_counter()
        try:
            result = complete(case.inp, prior, device=device)
            size, status = result.size, result.status.value
        except FittingError as error:  # e.g. EMPTY_SHAPE: no estimate, counted as failed
            size, status = None, f"failed: {error.reason}"
        elapsed = time.perf_counter() - started
        row = SizeCase(
            name=f"{case.name}-{views}v",
            species=prior.species,
            shape_source=source,
            views=views,
            views_used=len(case.inp.views),
            visibility=case.visibility,
            unoccluded=case.unoccluded,
            true_diameter_mm=1000.0 * true_diameter_m(case),
            completion_mm=1000.0 * size.equatorial_diameter_m if size else float("nan"),
            sphere_mm=1000.0 * sphere_diameter_m(case.inp.points_world, radius_bound_m),
            mask_mm=1000.0 * mask_diameter_m(case.inp.views),
            status=status,
            completion_s=elapsed,
            **_range_mm(size),
        )
        rows.append(row)
        if progress:
            progress(
                f"{row.name} ({source}): unoccluded {100 * row.unoccluded:.0f} %, true "
                f"{row.true_diameter_mm:.1f} mm, completion {row.completion_mm:.1f}, sphere "
                f"{row.sphere_mm:.1f}, mask {row.mask_mm:.1f} ({row.status})"
            )
    return rows


def _range_mm(size) -> dict:
    spread = None if size is None else size.diameter_range
    if spread is None:
        return {}
    return {"range_min_mm": 1000.0 * spread.min_m, "range_max_mm": 1000.0 * spread.max_m}


def summary(rows: Sequence[SizeCase]) -> list[dict]:
    """Per species and view count: mean absolute error (mm) of each estimate, over all cases
    and per unoccluded bin, with the case counts."""
    table = []
    for species in dict.fromkeys(row.species for row in rows):
        for views in sorted({row.views for row in rows if row.species == species}):
            group = [row for row in rows if row.species == species and row.views == views]
            entry = {
                "species": species,
                "views": views,
                "cases": len(group),
                "failed": sum(row.status.startswith("failed") for row in group),
                "bias_mm": _bias(group),
                "with_range": sum(row.truth_in_range() is not None for row in group),
                "truth_in_range": sum(bool(row.truth_in_range()) for row in group),
            }
            for estimate in ESTIMATES:
                entry[f"{estimate}_mae_mm"] = _mae(group, estimate)
            entry["bins"] = []
            for low, high in UNOCCLUDED_BINS:
                members = [row for row in group if low <= row.unoccluded < high]
                entry["bins"].append(
                    {
                        "unoccluded": [low, min(high, 1.0)],
                        "cases": len(members),
                        **{f"{e}_mae_mm": _mae(members, e) for e in ESTIMATES},
                    }
                )
            table.append(entry)
    return table


def _bias(rows: Sequence[SizeCase]) -> float:
    errors = [row.completion_mm - row.true_diameter_mm for row in rows]
    errors = [e for e in errors if np.isfinite(e)]
    return float(np.mean(errors)) if errors else float("nan")


def _mae(rows: Sequence[SizeCase], estimate: str) -> float:
    rows = [row for row in rows if not row.status.startswith("failed")]
    errors = [row.error_mm(estimate) for row in rows]
    errors = [e for e in errors if np.isfinite(e)]
    return float(np.mean(errors)) if errors else float("nan")


def markdown(rows: Sequence[SizeCase]) -> str:
    """The summary as one Markdown table: MAE per estimate, all cases, then per bin."""
    bins = " | ".join(
        f"completion MAE, {100 * low:.0f}-{100 * min(high, 1.0):.0f} % unoccluded"
        for low, high in UNOCCLUDED_BINS
    )
    lines = [
        "| species | views | cases (failed) | completion MAE (mm) | sphere MAE | mask MAE | "
        f"completion bias | truth in range / ranges | {bins} |",
        "|---|---|---|---|---|---|---|---|" + "---|" * len(UNOCCLUDED_BINS),
    ]
    for entry in summary(rows):
        cells = [f"{_cell(b['completion_mae_mm'])} ({b['cases']})" for b in entry["bins"]]
        lines.append(
            f"| {entry['species']} | {entry['views']} | {entry['cases']} ({entry['failed']}) | "
            f"**{_cell(entry['completion_mae_mm'])}** | {_cell(entry['sphere_mae_mm'])} | "
            f"{_cell(entry['mask_mae_mm'])} | {_signed(entry['bias_mm'])} | "
            f"{entry['truth_in_range']} / {entry['with_range']} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines) + "\n"


def _signed(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:+.2f}"


def _cell(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:.2f}"


def rows_json(rows: Sequence[SizeCase]) -> list[dict]:
    return [asdict(row) for row in rows]
