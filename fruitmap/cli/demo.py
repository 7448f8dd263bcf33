"""`fruitmap demo`: a small synthetic row, every fruit completed, the result scored.

Runs embedded (no servers): synth -> gather each fruit's points and views -> complete -> write
the `run` result layout -> score against the ground truth. Until the mapper lands, fruits are
associated across frames with the ground-truth label map (a perfect tracker); depth noise,
mask errors and occlusions are the robot's.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

_log = logging.getLogger(__name__)

MIN_POINTS = 50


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


def _write_points(path: Path, points) -> None:
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.PointCloud(points).export(path)


def _complete_all(sequence_dir: Path, run_dir: Path, species: str, device: str) -> list:
    from fruitmap.completer.pipeline import complete
    from fruitmap.completer.types import CompletionInput
    from fruitmap.errors import FittingError
    from fruitmap.evaluation.oracle_observations import fruit_views, gather_points
    from fruitmap.priors.prior import load_prior
    from fruitmap.run_results import FruitRecord
    from fruitmap.sequence import Sequence

    prior = load_prior(species, device=device)
    observations = gather_points(sequence_dir)
    records = []
    for truth in Sequence(sequence_dir).groundtruth.fruits:
        seen = observations.get(truth.id)
        if seen is None or len(seen.points_world) < MIN_POINTS:
            _log.info("fruit %d: too few observations, not completed", truth.id)
            records.append(
                FruitRecord(
                    truth.id,
                    species,
                    "insufficient_observations",
                    0 if seen is None else len(seen.frames),
                )
            )
            continue
        # The observed points too, so `fruitmap complete --points` can be tried on them.
        _write_points(run_dir / "observations" / f"{truth.id}.ply", seen.points_world)
        views = fruit_views(sequence_dir, truth.id)
        try:
            result = complete(
                CompletionInput(species, seen.points_world, views), prior, device=device
            )
        except FittingError as error:
            records.append(
                FruitRecord(
                    truth.id,
                    species,
                    "failed",
                    len(seen.frames),
                    extra={"status_message": error.message},
                )
            )
            continue
        print(
            f"  fruit {truth.id:3d}: {len(seen.points_world):5d} points, {len(views)} views, "
            f"{result.iterations:2d} iterations, {result.timings['total_s']:.2f} s, "
            f"{result.status.value}"
        )
        records.append(
            FruitRecord(
                truth.id,
                species,
                result.status.value,
                len(seen.frames),
                result.T_world_object,
                result.scale,
                result.vertices_world,
                result.faces,
                extra={
                    "latent": [float(x) for x in result.latent],
                    "iterations": result.iterations,
                    "converged": result.converged,
                    "time_s": result.timings["total_s"],
                    "status_message": result.status_message,
                    "observed_fraction": result.observed_fraction,
                    "contradicted_fraction": result.contradicted_fraction,
                    "points_contradicted_fraction": result.points_contradicted_fraction,
                },
            )
        )
    return records


def run_demo(args) -> int:
    import torch

    from fruitmap.evaluation.report import score_results, write_report
    from fruitmap.run_results import read_run_results, write_run_results
    from fruitmap.sequence import Sequence
    from fruitmap.synth.pipeline import SynthConfig, generate_sequence

    torch.set_num_threads(args.threads)
    out = Path(args.out)
    sequence_dir, run_dir, eval_dir = out / "sequence", out / "run", out / "eval"
    start = time.perf_counter()
    shapes_note = f" (shapes from {args.fruit_meshes})" if args.fruit_meshes else ""
    print(
        f"1/3 synth: {args.frames} frames of a {args.species} row with {args.fruits} fruits"
        + shapes_note
    )
    generate_sequence(
        SynthConfig(
            out=sequence_dir,
            species=args.species,
            n_fruits=args.fruits,
            n_frames=args.frames,
            seed=args.seed,
            overwrite=True,
            fruit_meshes=Path(args.fruit_meshes) if args.fruit_meshes else None,
        )
    )
    print("2/3 complete every fruit (embedded completer)")
    records = _complete_all(sequence_dir, run_dir, args.species, args.device)
    write_run_results(run_dir, records)
    print("3/3 score against the ground truth")
    report = score_results(read_run_results(run_dir), Sequence(sequence_dir).groundtruth)
    report_md = write_report(report, eval_dir, title=f"fruitmap demo ({args.species})")
    s = report["summary"]
    print(
        f"\n{s['matched_fruits']}/{s['true_fruits']} fruits completed and matched "
        f"({s['implausible_fruits']} of the completions reported implausible); "
        f"median chamfer {s['median_chamfer_mm'] or float('nan'):.2f} mm, "
        f"F-score@5mm {100 * (s['median_fscore'] or float('nan')):.1f} %, "
        f"E_rot {s['median_rotation_error_deg'] or float('nan'):.1f} deg, "
        f"E_tran {s['median_translation_error_mm'] or float('nan'):.1f} mm "
        f"({time.perf_counter() - start:.0f} s)"
    )
    print(
        f"sequence: {sequence_dir}\nresults:  {run_dir / 'fruits.json'} and {run_dir / 'meshes'}"
        f"\nreport:   {report_md}"
    )
    return 0
