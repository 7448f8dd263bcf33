"""`fruitmap bench rows`: the mapper end to end on synthetic rows (fruitmap.evaluation.
rows_benchmark): tracking counts per row and the completed fruits pooled per species, next to
perfect tracking, the oracle observations and a single 1 cm map. Writes OUT/rows.json and
OUT/rows.md; the rows and their evaluations stay in OUT/<row>/."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "rows", help="tracking and completion on synthetic rows (mapper end to end)",
        description=__doc__,
    )  # fmt: skip
    parser.add_argument("--species", default="sweet_pepper,strawberry")
    parser.add_argument("--seeds", default="0,1,2", help="rows with exact poses")
    parser.add_argument("--drift-seed", type=int, default=0, help="one more row with drift")
    parser.add_argument("--pose-noise", type=float, default=0.01, help="its drift (m per m)")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--fruits", type=int, default=12)
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--out", default="bench_out/rows", help="output folder")
    parser.add_argument("--resume", action="store_true", help="keep the evaluations already in OUT")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from fruitmap.evaluation.provenance import provenance
    from fruitmap.evaluation.rows_benchmark import RowsBenchmark, RowSpec, markdown
    from fruitmap.mapper.completers import InProcessCompleter

    torch.set_num_threads(args.threads)
    specs = []
    for species in args.species.split(","):
        specs += [RowSpec(species, int(seed)) for seed in args.seeds.split(",")]
        if args.pose_noise > 0:
            specs.append(RowSpec(species, args.drift_seed + 100, args.pose_noise))
    benchmark = RowsBenchmark(
        args.out,
        specs,
        InProcessCompleter(),
        frames=args.frames,
        fruits=args.fruits,
        resume=args.resume,
    )
    result = benchmark.run()
    out = Path(args.out)
    document = {
        **provenance(),
        "rows": result.rows,
    }
    (out / "rows.json").write_text(json.dumps(document, indent=2, default=str))
    table = markdown(result)
    (out / "rows.md").write_text(table)
    print(table)
    return 0
