"""`fruitmap bench completer`: speed and accuracy of the completer on fixed partial fruits.

For each species, the fixed cases of fruitmap.evaluation.partial_fruit_cases are completed with
the full default method, with the paper's exact sampling and latent weight (`paper`), and with
the paper's ablations (Table IV) side by side: points only (no rendering terms), and each term
removed in turn. The full method also runs through a real local
gRPC server (`fruitmap serve completer` in its own process on 127.0.0.1, as a deployed worker runs),
right after its in-process run on the same case, so the round
trip is compared pairwise on the same machine load. Metrics are those of fruitmap.evaluation
.metrics against the true mesh and pose. Writes OUT/completer.json (every case) and
OUT/completer.md (the summary table).

With --fruit-meshes DIR the true shapes are the meshes of DIR instead of procedural ones (object
frame, as `fruitmap scans import` writes real scans; the same folder `fruitmap synth
--fruit-meshes` takes), case i having mesh i mod N; --mesh-scale brings them to the species'
size, and the summary gains a table per mesh.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from fruitmap.completer.parameters import PRESETS

# name -> CompletionParams overrides; the full method, the paper's exact sampling and latent
# weight, and the paper's Table IV rows.
VARIANTS: dict[str, dict[str, bool | int | float]] = {
    "full": {},
    "paper": PRESETS["paper"].overrides(),
    "points_only": {"use_depth_term": False, "use_mask_term": False},
    "no_depth": {"use_depth_term": False},
    "no_mask": {"use_mask_term": False},
    "no_surface": {"use_surface_term": False},
    "no_latent": {"use_latent_term": False},
}
GRPC_VARIANT = "full_grpc"


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "completer",
        help="completer speed and accuracy on fixed synthetic partial fruits",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--species",
        action="append",
        help="species to run (repeatable; default sweet_pepper and strawberry)",
    )
    parser.add_argument("--count", type=int, default=20, help="cases per species (default 20)")
    parser.add_argument(
        "--first-case",
        type=int,
        default=0,
        help="number of the first case (default 0: the benchmark set; e.g. 1000: a held-out set "
        "of fresh shapes with the same visibility spread)",
    )
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    parser.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    parser.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated subset of {', '.join(VARIANTS)} (default all)",
    )
    parser.add_argument("--no-grpc", action="store_true", help="skip the gRPC round trip")
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="timed runs of the full method per case, in-process and gRPC alternating; the "
        "median is reported (default 3)",
    )
    parser.add_argument(
        "--prior", action="append", default=[], help="prior file to use for its species"
    )
    parser.add_argument(
        "--fruit-meshes",
        help="folder of object-frame meshes (e.g. real scans after `fruitmap scans import`) to "
        "use as the true shapes instead of procedural ones",
    )
    parser.add_argument(
        "--mesh-scale",
        type=float,
        default=1.0,
        help="scale applied to the --fruit-meshes shapes (e.g. 0.5 to bring 50-100 mm scans to "
        "strawberry size; default 1)",
    )
    parser.add_argument("--out", default="out/bench/completer", help="output folder")
    parser.set_defaults(func=run)


def _priors(species: list[str], files: list[str], device: str) -> dict:
    from fruitmap.priors.prior import load_prior

    priors = {}
    for path in files:
        prior = load_prior(path, device=device)
        priors[prior.species] = prior
    for name in species:
        if name not in priors:
            priors[name] = load_prior(name, device=device)
    return priors


def _scores(case, result) -> dict:
    from fruitmap.evaluation.metrics import (
        rotation_error_deg,
        shape_metrics,
        translation_error_mm,
    )

    if len(result.faces) == 0:
        return {"error": "empty mesh"}
    shape = shape_metrics((result.vertices_world, result.faces), case.mesh_world)
    return {
        "chamfer_mm": shape["chamfer_mm"],
        "fscore": shape["fscore"],
        "precision": shape["precision"],
        "recall": shape["recall"],
        "rotation_error_deg": rotation_error_deg(result.T_world_object, case.T_world_object),
        "translation_error_mm": translation_error_mm(result.T_world_object, case.T_world_object),
        "scale": float(result.scale),
        "iterations": int(result.iterations),
        "status": result.status.value,
        "observed_fraction": float(result.observed_fraction),
        "contradicted_fraction": float(result.contradicted_fraction),
        "points_contradicted_fraction": float(result.points_contradicted_fraction),
    }


def _run_one(case, overrides: dict, run) -> tuple[dict, object | None]:
    """One completion of `case` with `overrides`; the row and the result (None on failure)."""
    import dataclasses

    from fruitmap.errors import FruitmapError

    inp = dataclasses.replace(case.inp, params=case.inp.params.updated(**overrides))
    start = time.perf_counter()
    try:
        result = run(inp)
    except FruitmapError as error:
        return {"time_s": time.perf_counter() - start, "error": f"{error.reason}: {error}"}, None
    time_s = time.perf_counter() - start
    return {"time_s": time_s, **_scores(case, result)}, result


def _full_pair(case, base: dict, local, client, repeats: int) -> list[dict]:
    """The full method in-process and through gRPC, alternating `repeats` times; each row's
    time is the median of its repeats (the machine is shared, so single timings are noisy)."""
    local_times, remote_times = [], []
    for _ in range(repeats):
        local_row, result = _run_one(case, {}, local)
        remote_row, remote = _run_one(case, {}, client.complete)
        local_times.append(local_row["time_s"])
        remote_times.append(remote_row["time_s"])
    local_row["time_s"], remote_row["time_s"] = np.median(local_times), np.median(remote_times)
    local_row["repeat_times_s"], remote_row["repeat_times_s"] = local_times, remote_times
    if result is not None and remote is not None:
        remote_row["pose_difference"] = float(
            np.abs(remote.T_world_object - result.T_world_object).max()
        )
    return [
        {**base, "variant": "full", **local_row},
        {**base, "variant": GRPC_VARIANT, **remote_row},
    ]


def _mean(values) -> float:
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def _median(values) -> float:
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(values)) if values else float("nan")


def summarise(rows: list[dict]) -> dict:
    """Per species and variant: median time, mean (and median) accuracy, failures."""
    summary: dict = {}
    for species in dict.fromkeys(row["species"] for row in rows):
        summary[species] = {}
        for variant in dict.fromkeys(row["variant"] for row in rows):
            group = [r for r in rows if r["species"] == species and r["variant"] == variant]
            if not group:
                continue
            ok = [r for r in group if "error" not in r]
            entry = {
                "cases": len(group),
                "failed": len(group) - len(ok),
                "median_time_s": _median([r["time_s"] for r in ok]),
                "mean_time_s": _mean([r["time_s"] for r in ok]),
            }
            for key in ("chamfer_mm", "fscore", "rotation_error_deg", "translation_error_mm"):
                entry[f"mean_{key}"] = _mean([r.get(key) for r in ok])
                entry[f"median_{key}"] = _median([r.get(key) for r in ok])
            summary[species][variant] = entry
    return summary


def _grpc_overhead(rows: list[dict]) -> dict:
    """Pairwise gRPC / in-process time ratio of the full method, per species."""
    overhead = {}
    for species in dict.fromkeys(row["species"] for row in rows):
        local = {r["case"]: r for r in rows if r["species"] == species and r["variant"] == "full"}
        remote = [r for r in rows if r["species"] == species and r["variant"] == GRPC_VARIANT]
        ratios = [
            r["time_s"] / local[r["case"]]["time_s"]
            for r in remote
            if "error" not in r and r["case"] in local and "error" not in local[r["case"]]
        ]
        if ratios:
            overhead[species] = {
                "median_ratio": float(np.median(ratios)),
                "max_pose_difference": max(r.get("pose_difference", 0.0) for r in remote),
            }
    return overhead


def markdown_table(summary: dict, overhead: dict) -> str:
    lines = [
        "| species | variant | median (mean) time / fruit (s) | chamfer (mm) | F-score@5mm (%) "
        "| E_rot (deg) | E_tran (mm) | failed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for species, variants in summary.items():
        for variant, e in variants.items():
            lines.append(
                f"| {species} | {variant} | {e['median_time_s']:.3f} ({e['mean_time_s']:.3f}) "
                f"| {e['mean_chamfer_mm']:.2f} ({e['median_chamfer_mm']:.2f}) "
                f"| {100 * e['mean_fscore']:.1f} ({100 * e['median_fscore']:.1f}) "
                f"| {e['mean_rotation_error_deg']:.1f} ({e['median_rotation_error_deg']:.1f}) "
                f"| {e['mean_translation_error_mm']:.1f} "
                f"({e['median_translation_error_mm']:.1f}) | {e['failed']}/{e['cases']} |"
            )
    lines.append("")
    lines.append(
        "Accuracy columns: mean (median) over the cases; time: median (mean) over the cases of "
        "each case's median over the repeats."
    )
    for species, o in overhead.items():
        lines.append(
            f"- {species}: gRPC round trip / in-process time, median over cases: "
            f"{o['median_ratio']:.3f} (max |T_grpc - T_in_process| = "
            f"{o['max_pose_difference']:.2g})"
        )
    return "\n".join(lines) + "\n"


def shape_table(rows: list[dict], variant: str = "full") -> str:
    """Per species and given shape, the `variant`'s mean accuracy and the fits' statuses."""
    lines = [
        f"| species | shape | cases | chamfer (mm) | F-score@5mm (%) | E_rot (deg) | E_tran (mm) "
        f"| scale | statuses ({variant}) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for species in dict.fromkeys(row["species"] for row in rows):
        group = [r for r in rows if r["species"] == species and r["variant"] == variant]
        for shape in dict.fromkeys(r["shape"] for r in group):
            of_shape = [r for r in group if r["shape"] == shape]
            ok = [r for r in of_shape if "error" not in r]
            statuses = [r.get("status", r.get("error", "").split(":")[0]) for r in of_shape]
            counts = ", ".join(f"{statuses.count(v)} {v}" for v in dict.fromkeys(statuses))
            lines.append(
                f"| {species} | {shape} | {len(of_shape)} "
                f"| {_mean([r.get('chamfer_mm') for r in ok]):.2f} "
                f"| {100 * _mean([r.get('fscore') for r in ok]):.1f} "
                f"| {_mean([r.get('rotation_error_deg') for r in ok]):.1f} "
                f"| {_mean([r.get('translation_error_mm') for r in ok]):.1f} "
                f"| {_mean([r.get('scale') for r in ok]):.2f} | {counts} |"
            )
    return "\n".join(lines) + "\n"


def _start_server_process(args: argparse.Namespace):
    """`fruitmap serve completer` on a free loopback port; returns (process, port) once SERVING."""
    import socket
    import subprocess
    import sys

    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    command = [
        sys.executable,
        "-m",
        "fruitmap.cli.main",
        "--log-level",
        "WARNING",
        "serve",
        "completer",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--torch-threads",
        str(args.threads),
        "--device",
        args.device,
        "--max-concurrent",
        "1",
        "--grace-s",
        "0",
    ]
    for path in args.prior:
        command += ["--prior", path]
    process = subprocess.Popen(command)
    deadline = time.monotonic() + 300.0
    with grpc.insecure_channel(f"127.0.0.1:{port}") as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        while time.monotonic() < deadline and process.poll() is None:
            try:
                reply = stub.Check(health_pb2.HealthCheckRequest(), timeout=1.0)
                if reply.status == health_pb2.HealthCheckResponse.SERVING:
                    return process, port
            except grpc.RpcError:
                pass
            time.sleep(0.2)
    process.kill()
    raise RuntimeError("the benchmark's completer server did not become SERVING")


def run(args: argparse.Namespace) -> int:
    import torch

    from fruitmap.clients.completer_client import CompleterClient
    from fruitmap.completer.pipeline import complete
    from fruitmap.completer.request_codec import input_from_request, request_from_input
    from fruitmap.errors import InvalidArgumentError
    from fruitmap.evaluation.partial_fruit_cases import given_shapes, partial_fruit_cases

    species = args.species or ["sweet_pepper", "strawberry"]
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or args.count < 1 or args.repeats < 1 or args.first_case < 0:
        raise InvalidArgumentError(
            f"unknown variants {unknown}, or --count / --repeats < 1, or --first-case < 0 "
            f"(variants: {', '.join(VARIANTS)})",
            reason="BAD_ARG",
        )
    if not (np.isfinite(args.mesh_scale) and 0.05 <= args.mesh_scale <= 20.0):
        raise InvalidArgumentError(
            f"--mesh-scale {args.mesh_scale} is not in [0.05, 20]", reason="BAD_ARG"
        )
    if args.mesh_scale != 1.0 and args.fruit_meshes is None:
        raise InvalidArgumentError("--mesh-scale needs --fruit-meshes", reason="BAD_ARG")
    shapes = None
    if args.fruit_meshes is not None:
        shapes = given_shapes(args.fruit_meshes, args.mesh_scale)
    commit = _git_commit()  # now: the code and priors below are loaded at this commit
    torch.set_num_threads(args.threads)
    priors = _priors(species, args.prior, args.device)
    server = client = None
    if not args.no_grpc and "full" in variants:
        # A separate process, as a deployed worker is: torch work on a second thread of this
        # process slows torch on every other thread (a second OpenMP team; measured 1.1 -> 1.6 s
        # per pepper, scripts/openmp_team_effect.py).
        server, port = _start_server_process(args)
        client = CompleterClient(f"127.0.0.1:{port}", timeout_s=600.0)

    rows: list[dict] = []
    started = time.perf_counter()
    try:
        for name in species:
            prior = priors[name]

            def local(inp, prior=prior):
                return complete(inp, prior, device=args.device)

            generated = time.perf_counter()
            cases = partial_fruit_cases(name, args.count, args.first_case, shapes)
            for case in cases:
                # What a client sends (float32 points, millimetre depth PNGs), so that the
                # in-process and the gRPC runs complete exactly the same input.
                case.inp = input_from_request(request_from_input(case.inp))
            print(f"{name}: {len(cases)} cases in {time.perf_counter() - generated:.1f} s")
            # One untimed completion each way first: lazy imports, caches, thread pools.
            _run_one(cases[0], {}, local)
            if client is not None:
                _run_one(cases[0], {}, client.complete)
            for case in cases:
                base = {
                    "species": name,
                    "case": case.name,
                    "seed": case.seed,
                    "visibility": case.visibility,
                    "shape": case.shape_source,
                    "points": len(case.inp.points_world),
                    "views": len(case.inp.views),
                }
                for variant in variants:
                    if variant == "full" and client is not None:
                        rows.extend(_full_pair(case, base, local, client, args.repeats))
                    else:
                        row, _ = _run_one(case, VARIANTS[variant], local)
                        rows.append({**base, "variant": variant, **row})
                done = [r for r in rows if r["case"] == case.name]
                print(
                    f"  {case.name} ({case.shape_source}) visibility {case.visibility:.2f}: "
                    + ", ".join(
                        f"{r['variant']} {r.get('chamfer_mm', float('nan')):.2f} mm "
                        f"{r['time_s']:.2f} s"
                        for r in done
                    ),
                    flush=True,
                )
    finally:
        if client is not None:
            client.close()
        if server is not None:
            server.terminate()  # SIGTERM: graceful stop
            server.wait(timeout=60)

    summary = summarise(rows)
    overhead = _grpc_overhead(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    document = {
        "command": "fruitmap bench completer " + _argv_text(args),
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "git_commit": commit,
        "torch_threads": args.threads,
        "device": args.device,
        "duration_s": time.perf_counter() - started,
        "visibility_range": [
            min(r["visibility"] for r in rows),
            max(r["visibility"] for r in rows),
        ],
        "fruit_meshes": args.fruit_meshes,
        "mesh_scale": args.mesh_scale,
        "summary": summary,
        "grpc_overhead": overhead,
        "cases": rows,
    }
    (out / "completer.json").write_text(json.dumps(document, indent=2) + "\n")
    table = markdown_table(summary, overhead)
    if shapes is not None:
        table += "\nPer given shape (mean over its cases):\n\n" + shape_table(rows, variants[0])
    (out / "completer.md").write_text(table)
    print(table)
    print(f"wrote {out / 'completer.json'} and {out / 'completer.md'}")
    return 0


def _git_commit() -> str:
    """The commit the bench ran on (with `-dirty` when files differ), or "" outside git."""
    import subprocess

    try:
        return subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def _argv_text(args) -> str:
    parts = [f"--count {args.count}", f"--threads {args.threads}", f"--repeats {args.repeats}"]
    if args.first_case:
        parts.append(f"--first-case {args.first_case}")
    parts += [f"--species {s}" for s in args.species or []]
    if args.device != "cpu":
        parts.append(f"--device {args.device}")
    if args.variants != ",".join(VARIANTS):
        parts.append(f"--variants {args.variants}")
    if args.no_grpc:
        parts.append("--no-grpc")
    if args.fruit_meshes is not None:
        parts.append(f"--fruit-meshes {args.fruit_meshes}")
        if args.mesh_scale != 1.0:
            parts.append(f"--mesh-scale {args.mesh_scale:g}")
    return " ".join(parts)
