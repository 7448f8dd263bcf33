"""`fruitmap bench service`: a row through real servers (one mapper, one then two completer
workers) against the same row embedded (fruitmap.evaluation.service_benchmark). Writes
OUT/service.json."""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "service", help="a row through real servers against the embedded run", description=__doc__
    )
    parser.add_argument("--dataset", help="sequence folder; default: a synthetic row")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--fruits", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="bench_out/service", help="output folder")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fruitmap.evaluation import service_benchmark
    from fruitmap.synth.pipeline import SynthConfig, generate_sequence

    with tempfile.TemporaryDirectory(prefix="fruitmap-bench-service-row-") as tmp:
        dataset = args.dataset
        if dataset is None:
            dataset = Path(tmp) / "row"
            generate_sequence(
                SynthConfig(out=dataset, n_fruits=args.fruits, n_frames=args.frames, seed=args.seed)
            )
        result = service_benchmark.run(dataset)
    document = {
        "command": "fruitmap " + " ".join(sys.argv[1:]),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        **result,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "service.json").write_text(json.dumps(document, indent=2))
    print(json.dumps(document, indent=2))
    return 0
