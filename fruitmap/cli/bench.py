"""`fruitmap bench ...`: the benchmarks, one sub-command module each, registered below.

Each module in BENCH_MODULES exposes `register(subparsers)` adding its parser under `bench`
(with `set_defaults(func=...)`), like the top-level COMMAND_MODULES.
"""

from __future__ import annotations

import argparse
import importlib

BENCH_MODULES = [
    "fruitmap.cli.bench_completer",
    "fruitmap.cli.bench_synth",
    "fruitmap.cli.bench_decoder",
    "fruitmap.cli.bench_mapper",
    "fruitmap.cli.bench_rows",
    "fruitmap.cli.bench_service",
    "fruitmap.cli.bench_size",
    "fruitmap.cli.bench_throughput",
]


def register(subparsers) -> None:
    bench = subparsers.add_parser("bench", help="run a benchmark (numbers for docs/benchmarks.md)")
    which = bench.add_subparsers(dest="bench", metavar="BENCH", required=True)
    for name in BENCH_MODULES:
        importlib.import_module(name).register(which)


def add_bench_parser(subparsers, name: str, summary: str, doc: str) -> argparse.ArgumentParser:
    """The parser of `fruitmap bench NAME`: `summary` in the list, the module docstring `doc`
    as its --help."""
    return subparsers.add_parser(
        name, help=summary, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
