"""The `fruitmap` command line: one sub-command module per concept, registered below.

Each module in COMMAND_MODULES exposes `register(subparsers)`, which adds its parser(s) and sets
`func` to a function taking the parsed arguments and returning an exit code. Modules import their
heavy dependencies (torch, open3d) inside those functions so `fruitmap --version` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

COMMAND_MODULES = [
    "fruitmap.cli.serve",
    "fruitmap.cli.complete",
    "fruitmap.cli.run",
    "fruitmap.cli.stream",
    "fruitmap.cli.drill",
    "fruitmap.cli.bench",
    "fruitmap.cli.synth",
    "fruitmap.cli.demo",
    "fruitmap.cli.prior",
    "fruitmap.cli.species",
    "fruitmap.cli.scans",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fruitmap",
        description="Panoptic fruit mapping with shape completion and 7-DoF pose estimation.",
    )
    parser.add_argument(
        "--version", action="store_true", help="print package and API versions, then exit"
    )
    parser.add_argument(
        "--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"]
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def version_text() -> str:
    """Package and API versions; importing the generated code proves it is there and loads."""
    import google.protobuf
    import grpc

    import fruitmap
    from fruitmap.v1 import completer_pb2, mapper_pb2

    services = [
        completer_pb2.DESCRIPTOR.services_by_name["CompleterService"].full_name,
        mapper_pb2.DESCRIPTOR.services_by_name["MapperService"].full_name,
    ]
    return (
        f"fruitmap {fruitmap.__version__}\n"
        f"api {fruitmap.API_VERSION} ({', '.join(services)})\n"
        f"grpcio {grpc.__version__}, protobuf {google.protobuf.__version__}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=args.log_level, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    if args.version:
        print(version_text())
        return 0
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from fruitmap.errors import FruitmapError

    try:
        return int(args.func(args) or 0)
    except FruitmapError as error:
        print(f"fruitmap {args.command}: error: {error.message} [{error.reason}]", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
