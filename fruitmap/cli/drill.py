"""`fruitmap drill NAME`: a fault or load drill against real servers in their own processes.
Of the mapper service (fruitmap.evaluation.drills): mapper-kills, completer-kills, workers-down,
malformed-frames; without --dataset these first write a 640x480 synthetic row. Of the completer
workers through the robots' client (fruitmap.evaluation.completer_load): completer-load
(--requests at once to --workers workers, against the same one after another on one worker)
and completer-load-kills (the same while one worker is SIGKILLed --kills times). Of one
completer worker's input handling (fruitmap.evaluation.completer_fuzz): completer-fuzz
(--requests malformed requests of seven kinds; status codes, reasons and the worker's log size).
Prints the counts and writes OUT/<name>.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

DRILLS = (
    "mapper-kills",
    "completer-kills",
    "workers-down",
    "malformed-frames",
    "completer-load",
    "completer-load-kills",
    "completer-fuzz",
)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "drill", help="a fault drill of the mapper service", description=__doc__
    )
    from fruitmap.cli.synthetic_row import add_row_arguments

    parser.add_argument("name", choices=DRILLS)
    add_row_arguments(parser)
    parser.add_argument("--kills", type=int, default=10, help="mapper-kills, completer-kills")
    parser.add_argument("--down-s", type=float, default=30.0, help="workers-down")
    parser.add_argument("--count", type=int, default=1000, help="malformed-frames")
    parser.add_argument("--requests", type=int, default=200, help="completer-load*, completer-fuzz")
    parser.add_argument("--workers", type=int, default=2, help="completer-load*")
    parser.add_argument("--out", default="bench_out/drills", help="output folder")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fruitmap.cli.synthetic_row import dataset_or_synthetic_row
    from fruitmap.evaluation import drills
    from fruitmap.evaluation.provenance import provenance

    if args.name == "completer-fuzz":
        from fruitmap.evaluation.completer_fuzz import completer_fuzz

        return _write(args, provenance(), completer_fuzz(requests=args.requests, seed=args.seed))
    if args.name.startswith("completer-load"):
        from fruitmap.evaluation.completer_load import completer_load

        kills = args.kills if args.name == "completer-load-kills" else 0
        result = completer_load(requests=args.requests, workers=args.workers, kills=kills)
        return _write(args, provenance(), result)
    with dataset_or_synthetic_row(args) as dataset:
        if args.name == "mapper-kills":
            result = drills.mapper_kills(dataset, kills=args.kills, seed=args.seed)
        elif args.name == "completer-kills":
            result = drills.completer_kills(dataset, kills=args.kills)
        elif args.name == "workers-down":
            result = drills.workers_down(dataset, down_s=args.down_s)
        else:
            result = drills.malformed_frames(dataset, count=args.count, seed=args.seed)
    return _write(args, provenance(), result)


def _write(args: argparse.Namespace, source: dict, result: dict) -> int:
    document = {"drill": args.name, **source, **result}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.name}.json").write_text(json.dumps(document, indent=2))
    print(json.dumps(document, indent=2))
    return 0
