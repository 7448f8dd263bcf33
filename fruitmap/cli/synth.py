"""`fruitmap synth`: write a synthetic greenhouse sequence; `fruitmap montage`: picture one."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    synth = subparsers.add_parser(
        "synth",
        help="render a synthetic greenhouse row as a sequence folder with exact ground truth",
        description="Render a robot pass along a synthetic greenhouse row (RGB, depth with "
        "RealSense-like noise, segmenter-like instance masks, TUM poses) plus ground truth. "
        "Format: docs/sequences.md.",
    )
    synth.add_argument("--out", required=True, type=Path, help="sequence folder to write")
    synth.add_argument(
        "--species", default="sweet_pepper", help="sweet_pepper (default) or strawberry"
    )
    synth.add_argument("--fruits", type=int, default=30, help="number of fruits (default 30)")
    synth.add_argument("--frames", type=int, default=300, help="frames at 15 Hz (default 300)")
    synth.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    synth.add_argument(
        "--fruit-meshes",
        type=Path,
        help="folder of fruit meshes (ply/obj/stl) in the object frame, used as the true shapes",
    )
    synth.add_argument(
        "--pose-noise",
        type=float,
        default=0.0,
        metavar="M_PER_M",
        help="odometry drift of poses.txt in metres per metre travelled (true poses stay in "
        "groundtruth/poses_true.txt; default 0: exact)",
    )
    synth.add_argument("--overwrite", action="store_true", help="replace an existing sequence")
    synth.set_defaults(func=_run_synth)

    montage = subparsers.add_parser(
        "montage", help="a PNG of RGB, depth and instance frames of a sequence folder"
    )
    montage.add_argument("--dataset", required=True, type=Path, help="sequence folder")
    montage.add_argument("--out", required=True, type=Path, help="PNG to write")
    montage.add_argument(
        "--frames", type=int, default=3, help="how many frames, evenly spaced (default 3)"
    )
    montage.add_argument(
        "--scale", type=float, default=1.0, help="resize factor of the picture (default 1)"
    )
    montage.set_defaults(func=_run_montage)


def synth_config(args: argparse.Namespace, **settings):
    """The SynthConfig of a command's --species, --fruits, --frames, --seed and --fruit-meshes,
    with the other `settings` (out, overwrite, ...)."""
    from fruitmap.synth.pipeline import SynthConfig

    return SynthConfig(
        species=args.species,
        n_fruits=args.fruits,
        n_frames=args.frames,
        seed=args.seed,
        fruit_meshes=Path(args.fruit_meshes) if args.fruit_meshes else None,
        **settings,
    )


def _run_synth(args: argparse.Namespace) -> int:
    from fruitmap.synth.pipeline import generate_sequence

    config = synth_config(
        args, out=args.out, pose_noise_m_per_m=args.pose_noise, overwrite=args.overwrite
    )
    result = generate_sequence(config)
    t = result.timings_s
    print(
        f"wrote {result.n_frames} frames with {result.n_fruits} fruits to {result.out} "
        f"({result.n_triangles} triangles; scene {t['scene']:.1f} s, "
        f"{result.frames_per_second:.1f} frames/s)"
    )
    return 0


def _run_montage(args: argparse.Namespace) -> int:
    from fruitmap.sequence import Sequence
    from fruitmap.synth.montage import write_montage

    write_montage(Sequence(args.dataset), args.out, n_frames=args.frames, scale=args.scale)
    print(f"wrote {args.out}")
    return 0
