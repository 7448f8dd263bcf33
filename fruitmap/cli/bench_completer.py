"""`fruitmap bench completer`: speed and accuracy of the completer on fixed partial fruits.

For each species, the fixed cases of fruitmap.evaluation.partial_fruit_cases are completed with
the full default method, with the paper's exact sampling and latent weight (`paper`), and with
the paper's ablations (Table IV) side by side: points only (no rendering terms), and each term
removed in turn. The full method also runs through a real local gRPC server (`fruitmap serve
completer` in its own process on 127.0.0.1, as a deployed worker runs), right after its
in-process run on the same case, so the round trip is compared pairwise on the same machine
load. Metrics are those of fruitmap.evaluation.metrics against the true mesh and pose. Writes
OUT/completer.json (every case, the options and the parameters each variant used) and
OUT/completer.md (the summary table).

With --set hard the cases are the hard set (partial_fruit_cases: large leaves, a short stretch
of travel, 5-60 % seen), the convex hull of each case's points is scored beside the variants,
and the summary gains a table binned by the share of the surface seen.

With --fruit-meshes DIR the true shapes are the meshes of DIR instead of procedural ones (object
frame, as `fruitmap scans import` writes real scans; the same folder `fruitmap synth
--fruit-meshes` takes), case i having mesh i mod N; --mesh-scale brings them to the species'
size, and the summary gains a table per mesh.
"""

from __future__ import annotations

import argparse

from fruitmap.cli.bench import add_bench_parser
from fruitmap.evaluation.harness import VARIANTS

SUMMARY = "completer speed and accuracy on fixed synthetic partial fruits"


def register(subparsers) -> None:
    parser = add_bench_parser(subparsers, "completer", SUMMARY, __doc__)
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
    parser.add_argument(
        "--set",
        dest="case_set",
        choices=("standard", "hard"),
        default="standard",
        help="hard: 2-6 large leaves in front, five views from a 20 cm stretch of travel, "
        "5-60 %% of the surface seen, its own fruits; adds the convex hull of the points as a "
        "baseline and a table binned by the share seen (default standard)",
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


def config_from_args(args: argparse.Namespace):
    """The benchmark's configuration from the parsed command line."""
    from fruitmap.evaluation.completer_benchmark import DEFAULT_SPECIES, BenchmarkConfig

    return BenchmarkConfig(
        species=tuple(args.species or DEFAULT_SPECIES),
        count=args.count,
        first_case=args.first_case,
        threads=args.threads,
        device=args.device,
        variants=tuple(v.strip() for v in args.variants.split(",") if v.strip()),
        grpc=not args.no_grpc,
        repeats=args.repeats,
        prior_files=tuple(args.prior),
        fruit_meshes=args.fruit_meshes,
        mesh_scale=args.mesh_scale,
        case_set=args.case_set,
    )


def run(args: argparse.Namespace) -> int:
    from fruitmap.evaluation.completer_benchmark import CompleterBenchmark

    benchmark = CompleterBenchmark(
        config_from_args(args), progress=lambda line: print(line, flush=True)
    )
    report = benchmark.run()
    json_path, markdown_path = report.write(args.out)
    print(report.markdown())
    print(f"wrote {json_path} and {markdown_path}")
    return 0
