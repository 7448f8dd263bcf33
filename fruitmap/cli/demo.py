"""`fruitmap demo`: a small synthetic row, every fruit completed, the result scored.

Runs embedded (no servers): synth -> run (the mapper tracks the fruits, freezes them and hands
them to the completer) -> eval (scores against the ground truth, next to the same row through
the perfect tracker, so the cost of tracking shows). Depth noise, mask errors and occlusions
are the robot's.
"""

from __future__ import annotations

import time
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo", help="synthetic row -> completed fruits -> scores, in one process"
    )
    parser.add_argument(
        "--out", default="fruitmap-demo", help="output folder (default ./fruitmap-demo)"
    )
    parser.add_argument("--species", default="sweet_pepper", help="sweet_pepper or strawberry")
    parser.add_argument("--fruits", type=int, default=6, help="fruits in the row (default 6)")
    parser.add_argument("--frames", type=int, default=90, help="frames at 15 Hz (default 90)")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--fruit-meshes",
        help="folder of object-frame meshes (e.g. real scans after `fruitmap scans import`) to "
        "hang as the row's fruits instead of procedural ones (as `fruitmap synth --fruit-meshes`)",
    )
    parser.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.set_defaults(func=run_demo)


def run_demo(args) -> int:
    import torch

    from fruitmap.cli.run import summary_line
    from fruitmap.cli.synth import synth_config
    from fruitmap.evaluation.row_evaluation import evaluate_row
    from fruitmap.mapper.completers import InProcessCompleter
    from fruitmap.synth.pipeline import generate_sequence
    from fruitmap.torch_device import checked_device

    checked_device(args.device)
    torch.set_num_threads(args.threads)
    out = Path(args.out)
    sequence_dir, eval_dir = out / "sequence", out / "eval"
    start = time.perf_counter()
    shapes_note = f" (shapes from {args.fruit_meshes})" if args.fruit_meshes else ""
    print(
        f"1/2 synth: {args.frames} frames of a {args.species} row with {args.fruits} fruits"
        + shapes_note
    )
    generate_sequence(synth_config(args, out=sequence_dir, overwrite=True))
    print(
        "2/2 run and eval: map the row and complete every fruit (embedded mapper and "
        "completer), with the projective tracker and with the perfect tracker, and score both"
    )
    report = evaluate_row(sequence_dir, eval_dir, completer=InProcessCompleter(device=args.device))
    implausible = report["run"]["completion"]["summary"]["implausible_fruits"]
    print(f"\n{summary_line(report)}")
    print(f"({implausible} completions of the mapper run reported implausible; "
          f"{time.perf_counter() - start:.0f} s in all)")  # fmt: skip
    print(
        f"sequence: {sequence_dir}\nresults:  {eval_dir / 'run' / 'fruits.json'} and "
        f"{eval_dir / 'run' / 'meshes'}\nreport:   {eval_dir / 'report.md'}"
    )
    return 0
