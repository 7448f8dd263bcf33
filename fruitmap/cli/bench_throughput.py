"""`fruitmap bench throughput`: completions per second of completer workers, quiet and busy.

Measures the thread policy to run per host: how many worker processes, completion slots per
worker and torch threads per completion. Each configuration WxSxT of --configs is W real
`fruitmap serve completer` processes started with `--max-concurrent S --torch-threads T`
(fruitmap.evaluation.throughput_benchmark). The workers are started and sent one warm-up
completion per slot (not timed); then --requests completions of the benchmark's partial fruits
(--distinct-cases of them in turn) go through one round-robin client, W x S in flight at a time.

Loads: `quiet` (nothing else runs) and `contended` (--burner-processes pure-Python busy loops,
one core each, run beside the timed requests; their iterations/s show they ran).

Reported per configuration and load: completions/s, completions/s per usable core, the median
and p90 client-side latency of a completion, the busy (RESOURCE_EXHAUSTED) retries, failures by
reason, the burner's iterations/s, and the load average before the run. Timed: run it on an
otherwise idle machine. Writes OUT/throughput.json (every request's latency) and
OUT/throughput.md (the table), and prints the table.
"""

from __future__ import annotations

import argparse

from fruitmap.cli.bench import add_bench_parser

SUMMARY = "completions/s of completer workers per thread policy, quiet and contended"
DEFAULT_CONFIGS = "1x1x1,1x1x2,1x2x1,2x1x1,2x1x2"


def register(subparsers) -> None:
    parser = add_bench_parser(subparsers, "throughput", SUMMARY, __doc__)
    parser.add_argument(
        "--configs",
        default=DEFAULT_CONFIGS,
        help=f"comma-separated WORKERSxSLOTSxTHREADS (default {DEFAULT_CONFIGS})",
    )
    parser.add_argument(
        "--loads", default="quiet,contended", help="comma-separated quiet, contended (default both)"
    )
    parser.add_argument(
        "--requests", type=int, default=24, help="timed completions a row (default 24)"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="measure the whole grid this many times in turn; the table shows medians (default 1)",
    )
    parser.add_argument("--species", default="sweet_pepper", help="(default sweet_pepper)")
    parser.add_argument(
        "--distinct-cases", type=int, default=10, help="partial fruits sent in turn (default 10)"
    )
    parser.add_argument(
        "--burner-processes",
        type=int,
        default=1,
        help="competing busy loops under the contended load, one core each (default 1)",
    )
    parser.add_argument("--out", default="bench_out/throughput", help="output folder")
    parser.set_defaults(func=run)


def config_from_args(args: argparse.Namespace):
    """The benchmark's configuration from the parsed command line (InvalidArgumentError,
    BAD_ARG, for malformed --configs or --loads)."""
    from fruitmap.evaluation.throughput_benchmark import (
        ThroughputConfig,
        parse_configs,
        parse_loads,
    )

    return ThroughputConfig(
        configs=parse_configs(args.configs),
        loads=parse_loads(args.loads),
        requests=args.requests,
        repeats=args.repeats,
        species=args.species,
        distinct_cases=args.distinct_cases,
        burner_processes=args.burner_processes,
    )


def run(args: argparse.Namespace) -> int:
    from fruitmap.evaluation.throughput_benchmark import ThroughputBenchmark

    benchmark = ThroughputBenchmark(
        config_from_args(args), progress=lambda line: print(line, flush=True)
    )
    report = benchmark.run()
    json_path, markdown_path = report.write(args.out)
    print(report.markdown(args.out))
    print(f"wrote {json_path} and {markdown_path}")
    return 0
