"""`fruitmap bench mapper`: frames per second of the mapper's ingest (fruitmap.evaluation.
mapper_benchmark). Without --dataset it first writes a 640x480 synthetic row (--frames,
--fruits, --seed). Writes OUT/mapper.json and OUT/mapper.md."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(subparsers) -> None:
    from fruitmap.cli.bench import add_bench_parser
    from fruitmap.cli.synthetic_row import add_row_arguments

    parser = add_bench_parser(
        subparsers, "mapper", "ingest frames per second of the mapper (decode + track + fuse)",
        __doc__,
    )  # fmt: skip
    add_row_arguments(parser)
    parser.add_argument("--repeats", type=int, default=3, help="runs (default 3)")
    parser.add_argument(
        "--grpc", action="store_true", help="also through a real mapper server, 1 and N robots"
    )
    parser.add_argument("--robots", type=int, default=4, help="robots at once with --grpc")
    parser.add_argument("--out", default="bench_out/mapper", help="output folder")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fruitmap.cli.synthetic_row import dataset_or_synthetic_row
    from fruitmap.errors import InvalidArgumentError
    from fruitmap.evaluation.mapper_benchmark import MapperBenchmark, markdown
    from fruitmap.evaluation.provenance import provenance

    if args.repeats < 1:
        raise InvalidArgumentError("--repeats must be >= 1", reason="BAD_ARG")
    with dataset_or_synthetic_row(args) as dataset:
        result = MapperBenchmark(
            dataset, repeats=args.repeats, grpc=args.grpc, robots=args.robots
        ).run()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    document = {
        **provenance(),
        "synthetic_row": None if args.dataset else vars(args) | {"func": None},
        **result.to_dict(),
    }
    (out / "mapper.json").write_text(json.dumps(document, indent=2, default=str))
    table = markdown(result)
    (out / "mapper.md").write_text(table)
    print(table)
    return 0
