"""`fruitmap bench synth`: how fast `fruitmap synth` makes 640x480 sequences.

Generates the same sequence (fixed seed) `--repeats` times into a temporary folder and reports
the median over repeats of the frames per second of the frame loop (render, sensor model,
segmenter model, PNG writing), the CPU seconds per frame it used (all threads; on a shared
machine this, not the wall time, says what a quiet one would do), the wall time of the whole
command including the scene layout, and the load average. Writes OUT/synth.json and
OUT/synth.md (per-stage times are in the JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

from fruitmap.cli.bench import add_bench_parser

SUMMARY = "frames per second of synthetic sequence generation (640x480)"


def register(subparsers) -> None:
    parser = add_bench_parser(subparsers, "synth", SUMMARY, __doc__)
    parser.add_argument(
        "--species", action="append", help="repeatable; default sweet_pepper and strawberry"
    )
    parser.add_argument("--frames", type=int, default=300, help="frames (default 300)")
    parser.add_argument("--fruits", type=int, default=30, help="fruits (default 30)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per species (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="bench_out/synth", help="output folder")
    parser.set_defaults(func=run)


def _load() -> str:
    """1-minute load average: on a shared machine it says how much of the CPU the run had."""
    try:
        return f"{os.getloadavg()[0]:.1f}"
    except OSError:
        return "n/a"


def run(args: argparse.Namespace) -> int:
    from fruitmap.errors import InvalidArgumentError
    from fruitmap.evaluation.provenance import git_commit, machine
    from fruitmap.synth.pipeline import SynthConfig, generate_sequence

    if args.repeats < 1:
        raise InvalidArgumentError("--repeats must be >= 1", reason="BAD_ARG")
    species_list = args.species or ["sweet_pepper", "strawberry"]
    load_before = _load()
    results = []
    for species in species_list:
        runs = []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory(prefix="fruitmap-bench-synth-") as tmp:
                start = time.perf_counter()
                result = generate_sequence(
                    SynthConfig(
                        out=Path(tmp) / "seq",
                        species=species,
                        n_fruits=args.fruits,
                        n_frames=args.frames,
                        seed=args.seed,
                    )
                )
                total_s = time.perf_counter() - start
            runs.append({"total_s": total_s, **result.timings_s, "fps": result.frames_per_second})
        median = {key: statistics.median(run[key] for run in runs) for key in runs[0]}
        results.append(
            {
                "species": species,
                "frames": args.frames,
                "fruits": args.fruits,
                "triangles": result.n_triangles,
                "median": median,
                "runs": runs,
            }
        )
        print(
            f"{species}: {median['fps']:.1f} frames/s (frame loop), "
            f"{median['frames_cpu'] / args.frames:.3f} CPU s/frame, "
            f"{args.frames / median['total_s']:.1f} frames/s overall, "
            f"{median['total_s']:.1f} s for {args.frames} frames"
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {
        "command": "fruitmap bench synth "
        + " ".join(f"--species {s}" for s in species_list)
        + f" --frames {args.frames} --fruits {args.fruits} --repeats {args.repeats}",
        "machine": machine(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "load_before": load_before,
        "load_after": _load(),
        "results": results,
    }
    (out / "synth.json").write_text(json.dumps(report, indent=2) + "\n")
    lines = [
        f"`{report['command']}` on {report['machine']}, median of {args.repeats} runs, "
        f"640x480, load average before / after: {report['load_before']} / {report['load_after']}:",
        "",
        "| species | triangles | frames/s (frame loop, wall) | CPU s per frame (all threads) | "
        f"s for {args.frames} frames (overall, wall) | scene layout s |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        m, n = r["median"], r["frames"]
        lines.append(
            f"| {r['species']} | {r['triangles']} | {m['fps']:.1f} | {m['frames_cpu'] / n:.3f} | "
            f"{m['total_s']:.1f} | {m['scene']:.1f} |"
        )
    (out / "synth.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'synth.json'} and {out / 'synth.md'}")
    return 0
