"""`fruitmap bench service`: a row through real servers (one mapper, one then two completer
workers) against the same row embedded (fruitmap.evaluation.service_benchmark). Without
--dataset it first writes a 640x480 synthetic row. Writes OUT/service.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(subparsers) -> None:
    from fruitmap.cli.bench import add_bench_parser
    from fruitmap.cli.synthetic_row import add_row_arguments

    parser = add_bench_parser(
        subparsers, "service", "a row through real servers against the embedded run", __doc__
    )
    add_row_arguments(parser)
    parser.add_argument("--out", default="bench_out/service", help="output folder")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fruitmap.cli.synthetic_row import dataset_or_synthetic_row
    from fruitmap.evaluation import service_benchmark
    from fruitmap.evaluation.provenance import provenance

    with dataset_or_synthetic_row(args) as dataset:
        result = service_benchmark.run(dataset)
    document = {
        **provenance(),
        **result,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "service.json").write_text(json.dumps(document, indent=2))
    print(json.dumps(document, indent=2))
    return 0
