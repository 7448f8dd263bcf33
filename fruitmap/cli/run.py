"""`fruitmap run` and `fruitmap eval`: a sequence folder mapped and every fruit completed.

run (design brief Sec. 2): DIR/fruits.json, DIR/meshes/<id>.ply, DIR/background.ply, plus
DIR/observations/, DIR/tracking.json and DIR/run.json (services/mapper/pipeline.py).
eval: run twice (projective and perfect tracking) and score both against the ground truth:
DIR/report.json, DIR/report.md, DIR/errors.png (fruitmap/evaluation/row_evaluation.py).
Embedded (the mapper and the completer in this process) unless `--completer` names workers.
"""

from __future__ import annotations

import argparse
import contextlib


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", required=True, help="sequence folder (docs/sequences.md)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument(
        "--completer",
        help="completer workers HOST:PORT[,HOST:PORT...] or dns:///NAME:PORT; "
        "default: the completer in this process",
    )
    parser.add_argument(
        "--map-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a map setting (docs/mapper.md lists them), e.g. fruit_voxel_m=0.01; repeatable",
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="completions at once (default 1; 2 x the "
        "number of remote workers is a good start)",
    )  # fmt: skip
    parser.add_argument("--device", default="cpu", help="torch device in-process: cpu or cuda")
    parser.add_argument("--threads", type=int, default=2, help="torch threads in-process")
    from fruitmap.cli.client_options import add_client_security_arguments

    add_client_security_arguments(parser, server="--completer or --mapper")


def register(subparsers) -> None:
    run = subparsers.add_parser(
        "run",
        help="map a sequence folder and complete every fruit",
        description="Map a sequence (panoptic TSDF map, fruit tracking, freeze) and complete "
        "every fruit, embedded or with remote completers.",
    )
    _common(run)
    run.add_argument(
        "--mapper",
        help="a mapper server HOST:PORT: the row goes through it (a session, streamed frames, "
        "its export) instead of the mapper in this process; its completers are its own",
    )
    run.add_argument(
        "--perfect-tracking",
        action="store_true",
        help="associate fruits through the ground truth's labels (synthetic data only)",
    )
    run.add_argument("--no-completion", action="store_true", help="map only; fruits stay frozen")
    from fruitmap.cli.serve import add_species_arguments

    add_species_arguments(run, completer="the completer in this process (not --completer's)")
    run.set_defaults(func=_run)

    evaluate = subparsers.add_parser(
        "eval",
        help="run a synthetic sequence and score it against its ground truth",
        description="Run a sequence with the projective tracker and with the perfect "
        "(ground-truth) tracker, and score tracking and completion against the ground truth.",
    )
    _common(evaluate)
    evaluate.add_argument(
        "--no-perfect-tracking", action="store_true", help="skip the perfect-tracking run"
    )
    evaluate.add_argument(
        "--no-oracle", action="store_true", help="skip the oracle-observations reference"
    )
    evaluate.set_defaults(func=_eval)


def _settings(args):
    from fruitmap.mapper.settings import map_settings, parse_map_params

    return map_settings(**parse_map_params(args.map_param))


def _run_options(args, settings, completer) -> dict:
    """What run and eval pass alike to the mapper runs."""
    return {
        "settings": settings,
        "completer": completer,
        "completion_workers": args.workers,
        "progress": True,
    }


@contextlib.contextmanager
def _completer(args, needed: bool = True):
    """The completer of --completer (remote) or in this process; None if not `needed`."""
    import torch

    from fruitmap.cli.client_options import client_security_from_args
    from fruitmap.mapper.completers import make_completer
    from fruitmap.torch_device import checked_device

    if not needed:
        yield None
        return
    if not args.completer:
        checked_device(args.device)
        torch.set_num_threads(args.threads)
    security = client_security_from_args(args) if args.completer else None
    from fruitmap.mapper.species_table import definitions_from_files

    completer = make_completer(
        args.completer,
        device=args.device,
        security=security,
        priors_dir=getattr(args, "priors_dir", None) or "",
        definitions=tuple(definitions_from_files(getattr(args, "species_definitions", None) or ())),
    )
    try:
        yield completer
    finally:
        completer.close()


def _run(args: argparse.Namespace) -> int:
    from fruitmap.mapper.pipeline import run_sequence
    from fruitmap.mapper.species_table import mapper_species

    if args.mapper:
        return _run_remote(args)
    settings = _settings(args)
    species = mapper_species(args.species_definitions or (), args.priors_dir or "")
    with _completer(args, needed=not args.no_completion) as completer:
        summary = run_sequence(
            args.dataset,
            args.out,
            perfect_tracking=args.perfect_tracking,
            species=species,
            **_run_options(args, settings, completer),
        )
    statuses = ", ".join(f"{n} {s}" for s, n in sorted(summary.statuses.items())) or "none"
    print(
        f"{summary.frames} frames at {summary.ingest_fps:.1f} fps ingest; {summary.fruits} "
        f"fruits ({statuses}); {summary.discarded_candidates} unconfirmed candidates dropped; "
        f"{summary.wall_s:.1f} s in all\nresults: {summary.out / 'fruits.json'}"
    )
    return 0


def _run_remote(args: argparse.Namespace) -> int:
    """The row through a mapper server: stream, close (every fruit completed), export, unzip."""
    import io
    import zipfile
    from pathlib import Path

    from fruitmap.cli.client_options import client_security_from_args
    from fruitmap.cli.stream import stream_sequence
    from fruitmap.clients.mapper_client import MapperClient
    from fruitmap.errors import InvalidArgumentError
    from fruitmap.mapper.settings import parse_map_params

    flags = {
        "completer": "--completer",
        "perfect_tracking": "--perfect-tracking",
        "no_completion": "--no-completion",
        "priors_dir": "--priors-dir",
        "species_definitions": "--species-definition",
    }
    for flag, option in flags.items():
        if getattr(args, flag):
            raise InvalidArgumentError(
                f"{option} does not go with --mapper: the mapper server decides (fruitmap "
                "serve mapper --completer ... --priors-dir ... --species-definition ...)",
                reason="BAD_ARG",
            )
    security = client_security_from_args(args)
    session_id, summary, seconds = stream_sequence(
        args.dataset,
        args.mapper,
        map_params=parse_map_params(args.map_param),
        close=True,
        security=security,
    )
    with MapperClient(args.mapper, security=security) as client:
        archive = client.export_map(session_id)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    zipfile.ZipFile(io.BytesIO(archive)).extractall(out)
    print(
        f"session {session_id} on {args.mapper}: {summary.integrated} frames integrated "
        f"({summary.rejected} rejected) at {summary.integrated / max(seconds, 1e-9):.1f} fps; "
        f"every fruit completed\nresults: {out / 'fruits.json'}"
    )
    return 0


def _eval(args: argparse.Namespace) -> int:
    from pathlib import Path

    from fruitmap.evaluation.row_evaluation import evaluate_row

    settings = _settings(args)
    with _completer(args) as completer:
        report = evaluate_row(
            args.dataset,
            args.out,
            perfect_tracking=not args.no_perfect_tracking,
            oracle=not args.no_oracle,
            **_run_options(args, settings, completer),
        )
    print(summary_line(report))
    print(f"report: {Path(args.out) / 'report.md'}")
    return 0


def summary_line(report: dict) -> str:
    """One line per run of an eval report: tracking counts and median completion scores."""
    lines = []
    for name in ("run", "perfect_tracking", "oracle"):
        if name not in report:
            continue
        t, c = report[name]["tracking"], report[name]["completion"]["summary"]

        def median(key, scale=1.0, c=c):
            value = c.get(f"median_{key}")
            return float("nan") if value is None else scale * value

        tracking = (
            f"{t['map_fruits']} map fruits for {t['true_fruits']} true ({t['splits']} splits, "
            f"{t['merges']} merges, {t['false_fruits']} false, {t['misses']} missed); "
            if t
            else ""
        )
        lines.append(
            f"{name}: {tracking}{c['matched_fruits']} completed and matched: chamfer "
            f"{median('chamfer_mm'):.2f} mm, F-score@5mm {median('fscore', 100):.1f} %, "
            f"E_rot {median('rotation_error_deg'):.1f} deg, "
            f"E_tran {median('translation_error_mm'):.1f} mm"
        )
    return "\n".join(lines)
