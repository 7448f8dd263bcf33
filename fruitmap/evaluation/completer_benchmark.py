"""The completer benchmark: speed and accuracy on fixed partial fruits (`fruitmap bench completer`).

For each species, the cases of fruitmap.evaluation.harness (partial fruits in wire format) are
completed with each variant of `harness.VARIANTS`. The full method also runs through a real
`fruitmap serve completer` in its own process on 127.0.0.1 (fruitmap.rpc.local_server), right after
its in-process run on the same case and `repeats` times in turn, so that the round trip is
compared pairwise under the same machine load. `CompleterBenchmark(config).run()` returns a
`BenchmarkReport`: every case's completion, the summary per species and variant, the gRPC
overhead, and the parameters each variant used; `write(out)` saves completer.json and
completer.md.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from fruitmap.completer.decoder_work import DecoderWork
from fruitmap.errors import FruitmapError, InvalidArgumentError
from fruitmap.evaluation.decoder_floor import DecoderRates, combined, decoder_rates
from fruitmap.evaluation.harness import VARIANTS, Score, score, wire_cases, with_params
from fruitmap.evaluation.partial_fruit_cases import CASE_SETS
from fruitmap.evaluation.provenance import git_commit, machine

GRPC_VARIANT = "full_grpc"
DEFAULT_SPECIES = ("sweet_pepper", "strawberry")
ACCURACY_KEYS = ("chamfer_mm", "fscore", "rotation_error_deg", "translation_error_mm")


@dataclass(frozen=True)
class BenchmarkConfig:
    """What to run; every option of `fruitmap bench completer` but the output folder."""

    species: tuple[str, ...] = DEFAULT_SPECIES
    count: int = 20
    first_case: int = 0
    threads: int = 2
    device: str = "cpu"
    variants: tuple[str, ...] = tuple(VARIANTS)
    grpc: bool = True
    repeats: int = 3
    prior_files: tuple[str, ...] = ()
    fruit_meshes: str | None = None
    mesh_scale: float = 1.0
    case_set: str = "standard"  # or "hard" (partial_fruit_cases.CASE_SETS)

    def check(self) -> None:
        """InvalidArgumentError (BAD_ARG) for options that cannot make a benchmark."""
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown or self.count < 1 or self.repeats < 1 or self.first_case < 0:
            raise InvalidArgumentError(
                f"unknown variants {unknown}, or --count / --repeats < 1, or --first-case < 0 "
                f"(variants: {', '.join(VARIANTS)})",
                reason="BAD_ARG",
            )
        if not (np.isfinite(self.mesh_scale) and 0.05 <= self.mesh_scale <= 20.0):
            raise InvalidArgumentError(
                f"--mesh-scale {self.mesh_scale} is not in [0.05, 20]", reason="BAD_ARG"
            )
        if self.case_set not in CASE_SETS:
            raise InvalidArgumentError(
                f"--set {self.case_set}: one of {', '.join(CASE_SETS)}", reason="BAD_ARG"
            )
        if self.mesh_scale != 1.0 and self.fruit_meshes is None:
            raise InvalidArgumentError("--mesh-scale needs --fruit-meshes", reason="BAD_ARG")

    def command(self) -> str:
        """The command line of this configuration, every option spelled out (but --out)."""
        parts = ["fruitmap bench completer", *(f"--species {s}" for s in self.species)]
        parts += [f"--count {self.count}", f"--first-case {self.first_case}"]
        parts += [f"--threads {self.threads}", f"--device {self.device}"]
        parts += [f"--variants {','.join(self.variants)}", f"--repeats {self.repeats}"]
        parts += [f"--prior {path}" for path in self.prior_files]
        if not self.grpc:
            parts.append("--no-grpc")
        if self.fruit_meshes is not None:
            parts += [f"--fruit-meshes {self.fruit_meshes}", f"--mesh-scale {self.mesh_scale:g}"]
        if self.case_set != "standard":
            parts.append(f"--set {self.case_set}")
        return " ".join(parts)


@dataclass(frozen=True)
class CaseInfo:
    """One benchmark case as the rows name it."""

    species: str
    case: str
    seed: int
    visibility: float
    shape: str
    points: int
    views: int


@dataclass
class CaseRun:
    """One variant's completion of one case: its time and its score, or why it failed."""

    info: CaseInfo
    variant: str
    time_s: float
    score: Score | None = None
    error: str | None = None  # "REASON: message" of a FruitmapError, or "empty mesh"
    repeat_times_s: list[float] | None = None
    pose_difference: float | None = None  # gRPC only: max |T_grpc - T_in_process|
    decoder_work: dict[str, int] | None = None  # in-process only: DecoderWork.to_json()

    @property
    def ok(self) -> bool:
        return self.error is None

    def value(self, key: str) -> Any:
        return None if self.score is None else getattr(self.score, key)

    def to_json(self) -> dict[str, Any]:
        """The row of completer.json: the case, the variant, the time and the score's fields."""
        row: dict[str, Any] = {**asdict(self.info), "variant": self.variant, "time_s": self.time_s}
        if self.error is not None:
            row["error"] = self.error
        else:
            row.update(asdict(self.score))
        if self.repeat_times_s is not None:
            row["repeat_times_s"] = self.repeat_times_s
        if self.pose_difference is not None:
            row["pose_difference"] = self.pose_difference
        if self.decoder_work is not None:
            row["decoder_work"] = self.decoder_work
        return row


@dataclass(frozen=True)
class VariantSummary:
    """One species and variant over its cases: times over the successes, failures counted."""

    cases: int
    failed: int
    median_time_s: float
    mean_time_s: float
    mean: dict[str, float]  # accuracy key -> mean over the successes
    median: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        entry: dict[str, Any] = {
            "cases": self.cases,
            "failed": self.failed,
            "median_time_s": self.median_time_s,
            "mean_time_s": self.mean_time_s,
        }
        for key in ACCURACY_KEYS:
            entry[f"mean_{key}"] = self.mean[key]
            entry[f"median_{key}"] = self.median[key]
        return entry


@dataclass(frozen=True)
class GrpcOverhead:
    median_ratio: float  # gRPC round trip / in-process time, median over the cases
    max_pose_difference: float


@dataclass
class BenchmarkReport:
    config: BenchmarkConfig
    git_commit: str
    date_utc: str
    machine: str
    duration_s: float
    runs: list[CaseRun]
    parameters: dict[str, dict[str, dict[str, Any]]]  # species -> variant -> parameters used
    decoder_rates: dict[str, DecoderRates] = field(default_factory=dict)  # per species
    summary: dict[str, dict[str, VariantSummary]] = field(init=False)
    grpc_overhead: dict[str, GrpcOverhead] = field(init=False)
    decoder_floor: dict[str, DecoderFloor] = field(init=False)

    def __post_init__(self) -> None:
        self.summary = summarise(self.runs)
        self.grpc_overhead = grpc_overhead(self.runs)
        self.decoder_floor = decoder_floor(self.runs, self.decoder_rates)

    def to_json(self, out: str | Path | None = None) -> dict[str, Any]:
        """completer.json; `out`, the folder it is written to, completes the command line."""
        config = self.config
        return {
            "command": config.command() + (f" --out {out}" if out is not None else ""),
            "config": asdict(config),
            "date_utc": self.date_utc,
            "machine": self.machine,
            "git_commit": self.git_commit,
            "torch_threads": config.threads,
            "device": config.device,
            "duration_s": self.duration_s,
            "visibility_range": [
                min(run.info.visibility for run in self.runs),
                max(run.info.visibility for run in self.runs),
            ],
            "fruit_meshes": config.fruit_meshes,
            "mesh_scale": config.mesh_scale,
            "parameters": self.parameters,
            "summary": {
                species: {variant: entry.to_json() for variant, entry in variants.items()}
                for species, variants in self.summary.items()
            },
            "grpc_overhead": {species: asdict(o) for species, o in self.grpc_overhead.items()},
            "decoder_rates": {s: rates.to_json() for s, rates in self.decoder_rates.items()},
            "decoder_floor": {s: asdict(floor) for s, floor in self.decoder_floor.items()},
            "cases": [run.to_json() for run in self.runs],
        }

    def markdown(self) -> str:
        """The summary table; with given meshes, also the table per mesh of the first variant;
        for the hard set, the table binned by the share of the surface seen."""
        table = markdown_table(self.summary, self.grpc_overhead)
        table += floor_lines(self.decoder_floor)
        table += axis_flag_lines(self.runs)
        if self.config.case_set == "hard":
            table += "\nBy the share of the surface seen (mean over the bin's cases):\n\n"
            table += visibility_table(self.runs)
        if self.config.fruit_meshes is not None:
            table += "\nPer given shape (mean over its cases):\n\n" + shape_table(
                self.runs, self.config.variants[0]
            )
        return table

    def write(self, out: str | Path) -> tuple[Path, Path]:
        """OUT/completer.json (every case) and OUT/completer.md (the tables)."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "completer.json").write_text(json.dumps(self.to_json(out), indent=2) + "\n")
        (out / "completer.md").write_text(self.markdown())
        return out / "completer.json", out / "completer.md"


class CompleterBenchmark:
    """Runs a `BenchmarkConfig`; `progress` receives a line per species and per case."""

    def __init__(self, config: BenchmarkConfig, progress: Callable[[str], None] = print):
        config.check()
        self.config = config
        self._progress = progress

    def run(self) -> BenchmarkReport:
        import torch

        from fruitmap.evaluation.partial_fruit_cases import given_shapes

        config = self.config
        shapes = None
        if config.fruit_meshes is not None:
            shapes = given_shapes(config.fruit_meshes, config.mesh_scale)
        commit = git_commit()  # now: the code and priors below are loaded at this commit
        torch.set_num_threads(config.threads)
        priors = self._priors()
        runs: list[CaseRun] = []
        rates: dict[str, DecoderRates] = {}
        with self._remote() as remote:
            started = time.perf_counter()
            for species in config.species:
                species_runs, rates[species] = self._species(
                    species, priors[species], shapes, remote
                )
                runs += species_runs
        return BenchmarkReport(
            config=config,
            git_commit=commit,
            date_utc=datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
            machine=machine(),
            duration_s=time.perf_counter() - started,
            runs=runs,
            parameters=self._parameters(),
            decoder_rates=rates,
        )

    def _priors(self) -> dict:
        """The prior of each species: a --prior file for its species, else the shipped one."""
        from fruitmap.priors.prior import load_prior

        priors = {}
        for path in self.config.prior_files:
            prior = load_prior(path, device=self.config.device)
            priors[prior.species] = prior
        for name in self.config.species:
            if name not in priors:
                priors[name] = load_prior(name, device=self.config.device)
        return priors

    def _remote(self) -> _Remote:
        """The gRPC worker of the full method's round trip, when one is asked for. A separate
        process, as a deployed worker is: torch work on a second thread of this process slows
        torch on every other thread (decision 020)."""
        wanted = self.config.grpc and "full" in self.config.variants
        return _Remote(self.config) if wanted else _Remote(None)

    def _species(
        self, species: str, prior, shapes, remote: _Remote
    ) -> tuple[list[CaseRun], DecoderRates]:
        """The species' runs, and its decoder's large-batch rates measured before and after
        them (the floor of the same run)."""
        from fruitmap.completer.pipeline import complete

        def local(inp):
            return complete(inp, prior, device=self.config.device)

        generated = time.perf_counter()
        cases = wire_cases(
            species, self.config.count, self.config.first_case, shapes, self.config.case_set
        )
        self._progress(f"{species}: {len(cases)} cases in {time.perf_counter() - generated:.1f} s")
        # One untimed completion each way first: lazy imports, caches, thread pools.
        _attempt(cases[0], "full", local)
        if remote.complete is not None:
            _attempt(cases[0], "full", remote.complete)
        rates_before = decoder_rates(prior)
        runs: list[CaseRun] = []
        for case in cases:
            done: list[CaseRun] = []
            for variant in self.config.variants:
                if variant == "full" and remote.complete is not None:
                    done += _full_pair(case, local, remote.complete, self.config.repeats)
                else:
                    done.append(_attempt(case, variant, local))
            if self.config.case_set == "hard":
                done.append(hull_run(case))
            self._progress(
                f"  {case.name} ({case.shape_source}) visibility {case.visibility:.2f}: "
                + ", ".join(
                    f"{run.variant} {_chamfer(run):.2f} mm {run.time_s:.2f} s" for run in done
                )
            )
            runs += done
        return runs, combined(rates_before, decoder_rates(prior))

    def _parameters(self) -> dict[str, dict[str, dict[str, Any]]]:
        """Every parameter each variant used, per species (the species' defaults filled in)."""
        from fruitmap.completer.pipeline import resolved_params

        return {
            species: {
                variant: resolved_params(species, VARIANTS[variant]).model_dump()
                for variant in self.config.variants
            }
            for species in self.config.species
        }


class _Remote:
    """A local `fruitmap serve completer` and a client of it, or nothing (config None)."""

    def __init__(self, config: BenchmarkConfig | None):
        self._config = config
        self._server = self._client = None
        self.complete = None

    def __enter__(self) -> _Remote:
        if self._config is None:
            return self
        from fruitmap.clients.completer_client import CompleterClient
        from fruitmap.rpc.local_server import LocalServer

        config = self._config
        args = ["--torch-threads", str(config.threads), "--device", config.device]
        args += ["--max-concurrent", "1", "--grace-s", "0"]
        for path in config.prior_files:
            args += ["--prior", path]
        self._server = LocalServer("completer", args, startup_timeout_s=300.0).start()
        self._client = CompleterClient(self._server.address, timeout_s=600.0)
        self.complete = self._client.complete
        return self

    def __exit__(self, *_exc) -> None:
        if self._client is not None:
            self._client.close()
        if self._server is not None:
            self._server.stop(timeout_s=60.0)


def _chamfer(run: CaseRun) -> float:
    return run.score.chamfer_mm if run.ok else float("nan")


def _case_info(case) -> CaseInfo:
    return CaseInfo(
        species=case.species,
        case=case.name,
        seed=case.seed,
        visibility=case.visibility,
        shape=case.shape_source,
        points=len(case.inp.points_world),
        views=len(case.inp.views),
    )


def _attempt(case, variant: str, complete_fn) -> CaseRun:
    """One completion of `case` with the parameters of `variant`, timed and scored."""
    return _timed(case, variant, complete_fn)[0]


def _timed(case, variant: str, complete_fn):
    """(CaseRun, result or None) of one completion of `case` with `variant`'s parameters."""
    inp = with_params(case.inp, VARIANTS[variant])
    start = time.perf_counter()
    try:
        result = complete_fn(inp)
    except FruitmapError as error:
        failed = f"{error.reason}: {error}"
        return CaseRun(_case_info(case), variant, time.perf_counter() - start, error=failed), None
    time_s = time.perf_counter() - start
    work = result.decoder_work.to_json() if result.decoder_work is not None else None
    if len(result.faces) == 0:
        run = CaseRun(_case_info(case), variant, time_s, error="empty mesh", decoder_work=work)
        return run, result
    run = CaseRun(_case_info(case), variant, time_s, score=score(case, result), decoder_work=work)
    return run, result


def _full_pair(case, local, remote, repeats: int) -> list[CaseRun]:
    """The full method in-process and through gRPC, alternating `repeats` times; each run's
    time is the median of its repeats (the machine is shared, so single timings are noisy)."""
    local_times, remote_times = [], []
    for _ in range(repeats):
        local_run, result = _timed(case, "full", local)
        remote_run, remote_result = _timed(case, "full", remote)
        local_times.append(local_run.time_s)
        remote_times.append(remote_run.time_s)
    local_run.time_s, remote_run.time_s = np.median(local_times), np.median(remote_times)
    local_run.repeat_times_s, remote_run.repeat_times_s = local_times, remote_times
    remote_run.variant = GRPC_VARIANT
    if result is not None and remote_result is not None:
        remote_run.pose_difference = float(
            np.abs(remote_result.T_world_object - result.T_world_object).max()
        )
    return [local_run, remote_run]


def _mean(values) -> float:
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def _median(values) -> float:
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(values)) if values else float("nan")


def summarise(runs: list[CaseRun]) -> dict[str, dict[str, VariantSummary]]:
    """Per species and variant (in the order they ran): median time, mean (and median)
    accuracy, failures."""
    summary: dict[str, dict[str, VariantSummary]] = {}
    for species in dict.fromkeys(run.info.species for run in runs):
        summary[species] = {}
        for variant in dict.fromkeys(run.variant for run in runs):
            group = [r for r in runs if r.info.species == species and r.variant == variant]
            if not group:
                continue
            ok = [r for r in group if r.ok]
            summary[species][variant] = VariantSummary(
                cases=len(group),
                failed=len(group) - len(ok),
                median_time_s=_median([r.time_s for r in ok]),
                mean_time_s=_mean([r.time_s for r in ok]),
                mean={key: _mean([r.value(key) for r in ok]) for key in ACCURACY_KEYS},
                median={key: _median([r.value(key) for r in ok]) for key in ACCURACY_KEYS},
            )
    return summary


def grpc_overhead(runs: list[CaseRun]) -> dict[str, GrpcOverhead]:
    """Pairwise gRPC / in-process time ratio of the full method, per species."""
    overhead = {}
    for species in dict.fromkeys(run.info.species for run in runs):
        local = {r.info.case: r for r in runs if r.info.species == species and r.variant == "full"}
        remote = [r for r in runs if r.info.species == species and r.variant == GRPC_VARIANT]
        ratios = [
            r.time_s / local[r.info.case].time_s
            for r in remote
            if r.ok and r.info.case in local and local[r.info.case].ok
        ]
        if ratios:
            overhead[species] = GrpcOverhead(
                median_ratio=float(np.median(ratios)),
                max_pose_difference=max(r.pose_difference or 0.0 for r in remote),
            )
    return overhead


HULL_VARIANT = "convex_hull"
VISIBILITY_BINS = ((0.0, 0.2), (0.2, 0.4), (0.4, 1.0))


def hull_run(case) -> CaseRun:
    """The convex hull of the case's points scored as a completion (shape only: no pose).
    The points get the completer's own clean-up first (the largest DBSCAN cluster, eps 1 cm):
    the leaf and background points of dilated masks would otherwise blow the hull up."""
    from fruitmap.completer.initialisation import largest_cluster
    from fruitmap.evaluation.metrics import shape_metrics

    points = np.asarray(case.inp.points_world, dtype=np.float64)
    hull = trimesh.PointCloud(points[largest_cluster(points)]).convex_hull
    shape = shape_metrics((np.asarray(hull.vertices), np.asarray(hull.faces)), case.mesh_world)
    nan = float("nan")
    score_ = Score(
        chamfer_mm=shape["chamfer_mm"],
        fscore=shape["fscore"],
        precision=shape["precision"],
        recall=shape["recall"],
        rotation_error_deg=nan,
        translation_error_mm=nan,
        scale=nan,
        iterations=0,
        status="hull",
        observed_fraction=nan,
        contradicted_fraction=nan,
        points_contradicted_fraction=nan,
    )
    return CaseRun(_case_info(case), HULL_VARIANT, 0.0, score=score_)


def visibility_table(runs: list[CaseRun], bins=VISIBILITY_BINS) -> str:
    """Per species and variant, mean chamfer / F-score / E_tran in each bin of the share seen."""
    header = " | ".join(f"{100 * lo:.0f}-{100 * min(hi, 1.0):.0f} % seen" for lo, hi in bins)
    lines = [
        f"| species | variant | {header} |",
        "|---|---|" + "---|" * len(bins),
    ]
    for species in dict.fromkeys(run.info.species for run in runs):
        for variant in dict.fromkeys(run.variant for run in runs if run.info.species == species):
            cells = []
            for low, high in bins:
                group = [
                    r
                    for r in runs
                    if r.info.species == species
                    and r.variant == variant
                    and r.ok
                    and low <= r.info.visibility < high
                ]
                if not group:
                    cells.append("-")
                    continue
                chamfer = _mean([r.value("chamfer_mm") for r in group])
                fscore = 100 * _mean([r.value("fscore") for r in group])
                tran = _mean([r.value("translation_error_mm") for r in group])
                tran_text = "" if not np.isfinite(tran) else f" / {tran:.1f}"
                cells.append(f"{chamfer:.2f} / {fscore:.1f}{tran_text} ({len(group)})")
            lines.append(f"| {species} | {variant} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Cells: chamfer mm / F-score@5mm % / E_tran mm (cases); the hull has no pose.")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class DecoderFloor:
    """The full method's time against its decoder work at large-batch rates, per species."""

    cases: int
    median_time_s: float
    median_floor_s: float
    ratio: float  # median time / median floor
    median_case_ratio: float  # median over the cases of time / floor
    median_forward_points: float
    median_jacobian_points: float
    median_calls: float
    rates: DecoderRates


def decoder_floor(runs: list[CaseRun], rates: dict[str, DecoderRates]) -> dict[str, DecoderFloor]:
    """Per species with rates: the in-process full method's successful runs against the floor."""
    floors = {}
    for species, species_rates in rates.items():
        group = [
            r
            for r in runs
            if r.info.species == species and r.variant == "full" and r.ok and r.decoder_work
        ]
        if not group:
            continue
        work = [DecoderWork(**r.decoder_work) for r in group]
        floor = [species_rates.floor_s(w) for w in work]
        times = [r.time_s for r in group]
        floors[species] = DecoderFloor(
            cases=len(group),
            median_time_s=_median(times),
            median_floor_s=_median(floor),
            ratio=_median(times) / _median(floor),
            median_case_ratio=_median([t / f for t, f in zip(times, floor, strict=True)]),
            median_forward_points=_median([w.forward_points for w in work]),
            median_jacobian_points=_median([w.jacobian_points for w in work]),
            median_calls=_median([w.forward_calls + w.jacobian_calls for w in work]),
            rates=species_rates,
        )
    return floors


# An axis further off than this is a wrong answer, not an imprecise one (issue targets).
WRONG_AXIS_DEG = 45.0


def axis_flag_lines(runs: list[CaseRun], variant: str = "full") -> str:
    """Per species, how the `variant`'s fits with the axis more than WRONG_AXIS_DEG off were
    reported: implausible, converged with the axis undetermined (pose_spread), or converged as
    if the data fixed the axis; and how many of the others were flagged undetermined."""
    lines = []
    for species in dict.fromkeys(run.info.species for run in runs):
        ok = [r for r in runs if r.info.species == species and r.variant == variant and r.ok]
        if not ok:
            continue
        wrong = [r for r in ok if r.value("rotation_error_deg") > WRONG_AXIS_DEG]
        right = [r for r in ok if r.value("rotation_error_deg") <= WRONG_AXIS_DEG]
        implausible = sum(r.value("status") == "implausible" for r in wrong)
        undetermined = sum(
            r.value("status") != "implausible" and r.value("axis_determined") is False
            for r in wrong
        )
        spread = sum(r.value("axis_determined") is not None for r in ok)
        right_flagged = sum(
            r.value("status") == "implausible" or r.value("axis_determined") is False for r in right
        )
        lines.append(
            f"- {species}: {len(wrong)} of {len(ok)} fits with the axis > {WRONG_AXIS_DEG:g} deg "
            f"off: {implausible} implausible, {undetermined} axis undetermined, "
            f"{len(wrong) - implausible - undetermined} reported as if the axis were fixed; "
            f"{right_flagged} of the other {len(right)} flagged (implausible or axis "
            f"undetermined); pose spread measured for {spread}"
        )
    return "\n".join(lines) + ("\n" if lines else "")


def floor_lines(floors: dict[str, DecoderFloor]) -> str:
    """The decoder-floor lines under the summary table (empty without measurements)."""
    lines = []
    for species, f in floors.items():
        lines.append(
            f"- {species}: decoder floor {1000 * f.median_floor_s:.0f} ms a fruit (median "
            f"{f.median_forward_points / 1000:.0f}k points forward-only at "
            f"{f.rates.forward_us_per_point:.2f} us/pt + {f.median_jacobian_points / 1000:.0f}k "
            f"with Jacobians at {f.rates.jacobian_us_per_point:.2f} us/pt, large batches, this "
            f"run; {f.median_calls:.0f} decoder calls); median time / floor = {f.ratio:.2f} "
            f"(per case, median {f.median_case_ratio:.2f})"
        )
    return "\n".join(lines) + ("\n" if lines else "")


def markdown_table(
    summary: dict[str, dict[str, VariantSummary]], overhead: dict[str, GrpcOverhead]
) -> str:
    lines = [
        "| species | variant | median (mean) time / fruit (s) | chamfer (mm) | F-score@5mm (%) "
        "| E_rot (deg) | E_tran (mm) | failed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for species, variants in summary.items():
        for variant, e in variants.items():
            mean, median = e.mean, e.median
            lines.append(
                f"| {species} | {variant} | {e.median_time_s:.3f} ({e.mean_time_s:.3f}) "
                f"| {mean['chamfer_mm']:.2f} ({median['chamfer_mm']:.2f}) "
                f"| {100 * mean['fscore']:.1f} ({100 * median['fscore']:.1f}) "
                f"| {mean['rotation_error_deg']:.1f} ({median['rotation_error_deg']:.1f}) "
                f"| {mean['translation_error_mm']:.1f} "
                f"({median['translation_error_mm']:.1f}) | {e.failed}/{e.cases} |"
            )
    lines.append("")
    lines.append(
        "Accuracy columns: mean (median) over the cases; time: median (mean) over the cases of "
        "each case's median over the repeats."
    )
    for species, o in overhead.items():
        lines.append(
            f"- {species}: gRPC round trip / in-process time, median over cases: "
            f"{o.median_ratio:.3f} (max |T_grpc - T_in_process| = "
            f"{o.max_pose_difference:.2g})"
        )
    return "\n".join(lines) + "\n"


def shape_table(runs: list[CaseRun], variant: str = "full") -> str:
    """Per species and given shape, the `variant`'s mean accuracy and the fits' statuses."""
    lines = [
        f"| species | shape | cases | chamfer (mm) | F-score@5mm (%) | E_rot (deg) | E_tran (mm) "
        f"| scale | statuses ({variant}) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for species in dict.fromkeys(run.info.species for run in runs):
        group = [r for r in runs if r.info.species == species and r.variant == variant]
        for shape in dict.fromkeys(r.info.shape for r in group):
            of_shape = [r for r in group if r.info.shape == shape]
            ok = [r for r in of_shape if r.ok]
            statuses = [r.score.status if r.ok else r.error.split(":")[0] for r in of_shape]
            counts = ", ".join(f"{statuses.count(v)} {v}" for v in dict.fromkeys(statuses))
            lines.append(
                f"| {species} | {shape} | {len(of_shape)} "
                f"| {_mean([r.value('chamfer_mm') for r in ok]):.2f} "
                f"| {100 * _mean([r.value('fscore') for r in ok]):.1f} "
                f"| {_mean([r.value('rotation_error_deg') for r in ok]):.1f} "
                f"| {_mean([r.value('translation_error_mm') for r in ok]):.1f} "
                f"| {_mean([r.value('scale') for r in ok]):.2f} | {counts} |"
            )
    return "\n".join(lines) + "\n"
