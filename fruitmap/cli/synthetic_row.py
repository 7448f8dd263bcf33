"""The `--dataset` of a benchmark or drill, or a synthetic 640x480 row made for the run."""

from __future__ import annotations

import argparse
import contextlib
import tempfile
from collections.abc import Iterator
from pathlib import Path


def add_row_arguments(parser: argparse.ArgumentParser, *, fruits: int = 12) -> None:
    parser.add_argument("--dataset", help="sequence folder; default: a synthetic row")
    parser.add_argument("--species", default="sweet_pepper", help="of the synthetic row")
    parser.add_argument("--frames", type=int, default=300, help="of the synthetic row")
    parser.add_argument("--fruits", type=int, default=fruits, help="of the synthetic row")
    parser.add_argument("--seed", type=int, default=0, help="of the synthetic row")


@contextlib.contextmanager
def dataset_or_synthetic_row(args: argparse.Namespace) -> Iterator[Path]:
    """`args.dataset`, or a row of --species, --frames, --fruits, --seed written to a
    temporary folder (removed afterwards)."""
    if args.dataset:
        yield Path(args.dataset)
        return
    from fruitmap.synth.pipeline import generate_row

    with tempfile.TemporaryDirectory(prefix="fruitmap-row-") as tmp:
        folder = Path(tmp) / "row"
        print(f"synth: {args.frames} frames, {args.fruits} {args.species}, seed {args.seed}")
        generate_row(
            folder, species=args.species, fruits=args.fruits, frames=args.frames, seed=args.seed
        )
        yield folder
