"""`fruitmap drill NAME`: a fault drill of the mapper service against real servers in their
own processes (fruitmap.evaluation.drills): mapper-kills, completer-kills, workers-down,
malformed-frames. Without --dataset it first writes a 640x480 synthetic row. Prints the counts
and writes OUT/<name>.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

DRILLS = ("mapper-kills", "completer-kills", "workers-down", "malformed-frames")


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
    parser.add_argument("--out", default="bench_out/drills", help="output folder")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fruitmap.cli.synthetic_row import dataset_or_synthetic_row
    from fruitmap.evaluation import drills
    from fruitmap.evaluation.provenance import provenance

    with dataset_or_synthetic_row(args) as dataset:
        if args.name == "mapper-kills":
            result = drills.mapper_kills(dataset, kills=args.kills, seed=args.seed)
        elif args.name == "completer-kills":
            result = drills.completer_kills(dataset, kills=args.kills)
        elif args.name == "workers-down":
            result = drills.workers_down(dataset, down_s=args.down_s)
        else:
            result = drills.malformed_frames(dataset, count=args.count, seed=args.seed)
    document = {
        "drill": args.name,
        **provenance(),
        **result,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.name}.json").write_text(json.dumps(document, indent=2))
    print(json.dumps(document, indent=2))
    return 0
