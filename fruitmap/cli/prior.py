"""`fruitmap prior train | list | eval`: train, list and evaluate DeepSDF shape priors."""

from __future__ import annotations

import argparse
import fnmatch
import json
from pathlib import Path

from fruitmap.errors import InvalidArgumentError, NotFoundError


def register(subparsers) -> None:
    prior = subparsers.add_parser("prior", help="train, list and evaluate shape priors")
    which = prior.add_subparsers(dest="prior_command", metavar="ACTION", required=True)

    train = which.add_parser(
        "train",
        help="train a DeepSDF prior on procedural shapes or a folder of meshes",
        description="Auto-decoder training (latent 32, clamped L1, code regularisation).",
    )
    train.add_argument(
        "--species",
        required=True,
        help="species name stored in the prior; one fruitmap does not ship needs --definition, "
        "or gets a definition derived from the meshes' sizes (written beside --out as NAME.yaml)",
    )
    train.add_argument(
        "--definition", metavar="FILE", help="species definition (YAML/JSON) stored in the prior"
    )
    source = train.add_mutually_exclusive_group(required=True)
    source.add_argument("--procedural", metavar="SPECIES", help="train on procedural shapes")
    source.add_argument("--meshes", metavar="DIR", help="train on the scans/meshes in DIR")
    train.add_argument("--count", type=int, help="number of procedural shapes (seeds 0..N-1)")
    train.add_argument("--seed-start", type=int, default=0, help="first procedural seed")
    _add_mesh_filters(train)
    train.add_argument("--out", required=True, help="prior file to write (.pt)")
    train.add_argument("--epochs", type=int, help="epochs (default: TrainingConfig)")
    train.add_argument("--shapes-per-batch", type=int)
    train.add_argument("--points-per-shape", type=int)
    train.add_argument("--width", type=int, help="hidden width (default 128)")
    train.add_argument("--layers", type=int, help="hidden layers (default 4)")
    train.add_argument("--skip", type=int, help="skip-connection layer (default none)")
    train.add_argument("--radius-bound", type=float, help="metres; default from the species")
    train.add_argument("--clamp", type=float, help="metres; default from the species")
    train.add_argument(
        "--augment",
        type=int,
        default=0,
        metavar="N",
        help="add N deformed or mixed shapes per training shape (fruitmap.priors.augmentation;"
        " default 0)",
    )
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    train.add_argument("--device", default="cpu")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(func=run_train)

    loo = which.add_parser(
        "loo",
        help="leave-one-out over scans: train without each one, with and without augmentation, "
        "and fit the one left out",
        description=(
            "For each scan in turn, train priors on the others (one per --augment count, equal"
            " optimiser steps) and fit the held-out scan at known pose (chamfer, F-score, "
            "equatorial diameter error); with --partial-cases also complete it from partial "
            "views (1 and 5 views) beside the naive diameter estimates."
        ),
    )
    loo.add_argument("--species", required=True, help="species name of the priors")
    loo.add_argument("--definition", metavar="FILE", help="species definition (default: derived)")
    loo.add_argument("--meshes", metavar="DIR", required=True, help="the scans")
    _add_mesh_filters(loo)
    loo.add_argument("--steps", type=int, default=1500, help="optimiser steps per prior")
    loo.add_argument(
        "--augment",
        type=int,
        action="append",
        help="new shapes per training scan, one prior each (repeatable; default 0 and 12)",
    )
    loo.add_argument("--partial-cases", type=int, default=0, help="per view count (default 0)")
    loo.add_argument("--width", type=int, help="hidden width (default 128)")
    loo.add_argument("--seed", type=int, default=0)
    loo.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    loo.add_argument("--device", default="cpu")
    loo.add_argument("--out", required=True, help="folder for loo.json, loo.md and the priors")
    loo.set_defaults(func=run_loo)

    listing = which.add_parser("list", help="the shipped priors and their metadata")
    listing.add_argument("--json", action="store_true", help="machine-readable output")
    listing.set_defaults(func=run_list)

    evaluate = which.add_parser(
        "eval",
        help="latent-only fit at known pose to held-out shapes: chamfer and F-score@5mm",
    )
    evaluate.add_argument("prior", help="shipped species name or prior file")
    evaluate.add_argument("--count", type=int, default=20, help="held-out procedural shapes")
    evaluate.add_argument("--seed-offset", type=int, default=0, help="offset into HELD_OUT_SEEDS")
    evaluate.add_argument("--meshes", metavar="DIR", help="fit these meshes instead (scans)")
    _add_mesh_filters(evaluate)
    evaluate.add_argument(
        "--mesh-scale",
        type=float,
        default=1.0,
        metavar="S",
        help="scale the meshes by S about their centre (e.g. 0.5: fruit scans to strawberry size)",
    )
    evaluate.add_argument(
        "--surface-only", action="store_true", help="fit to surface points only (no SDF samples)"
    )
    evaluate.add_argument("--threads", type=int, default=2)
    evaluate.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    evaluate.add_argument("--json", dest="json_out", help="write the full result as JSON here")
    evaluate.add_argument("--markdown", help="write the table as Markdown here")
    evaluate.set_defaults(func=run_eval)


def _add_mesh_filters(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--include", action="append", help="glob on file names (repeatable)")
    parser.add_argument("--exclude", action="append", help="glob on file names (repeatable)")
    parser.add_argument("--units", default="auto", help="scan units (auto, m, mm, ...)")
    parser.add_argument("--up-axis", help="scan axis to the peduncle (default: automatic)")


def _mesh_files(args) -> list[Path]:
    from fruitmap.shapes.scan_import import SCAN_SUFFIXES

    folder = Path(args.meshes)
    if not folder.is_dir():
        raise NotFoundError(f"mesh folder {folder}: no such folder", reason="MESHES_NOT_FOUND")
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in SCAN_SUFFIXES)
    if args.include:
        paths = [p for p in paths if any(fnmatch.fnmatch(p.name, g) for g in args.include)]
    if args.exclude:
        paths = [p for p in paths if not any(fnmatch.fnmatch(p.name, g) for g in args.exclude)]
    if not paths:
        raise InvalidArgumentError(
            f"no meshes ({', '.join(SCAN_SUFFIXES)}) left in {folder} after the filters",
            reason="NO_TRAINING_SHAPES",
        )
    return paths


def _load_meshes(args) -> tuple[list, str]:
    """The usable meshes of --meshes DIR and a description of them for the prior's metadata."""
    meshes, used = _usable_meshes(args)
    return meshes, f"meshes from {Path(args.meshes).name}/: " + ", ".join(used)


def _usable_meshes(args) -> tuple[list, list[str]]:
    """(meshes, file names) of the usable meshes of --meshes DIR; the others are skipped with
    their reason (stderr), and NO_USABLE_MESH lists them all when none is left."""
    import sys

    from fruitmap.errors import FruitmapError
    from fruitmap.shapes.scan_import import SCAN_SUFFIXES, import_scan

    folder = Path(args.meshes)
    if not folder.is_dir():
        raise NotFoundError(f"mesh folder {folder}: no such folder", reason="MESHES_NOT_FOUND")
    meshes, used, skipped = [], [], []
    for path in sorted(p for p in folder.iterdir() if p.is_file()):
        why = _filtered_out(path, args, SCAN_SUFFIXES)
        if why is None:
            try:
                meshes.append(import_scan(path, units=args.units, up_axis=args.up_axis))
                used.append(path.name)
                continue
            except FruitmapError as error:
                why = f"{error.message} [{error.reason}]"
        skipped.append(f"{path.name}: {why}")
    if not meshes:
        listing = "; ".join(skipped) or "the folder is empty"
        raise InvalidArgumentError(
            f"no usable mesh in {folder}: {listing}",
            reason="NO_USABLE_MESH",
            metadata={"skipped": len(skipped)},
        )
    for line in skipped:
        print(f"skipped {line}", file=sys.stderr)
    return meshes, used


def _filtered_out(path: Path, args, suffixes) -> str | None:
    """Why `path` is not a training mesh by its name (None: it is one to import)."""
    if path.suffix.lower() not in suffixes:
        return f"not a mesh file ({', '.join(suffixes)})"
    if args.include and not any(fnmatch.fnmatch(path.name, g) for g in args.include):
        return "not matched by --include"
    if args.exclude and any(fnmatch.fnmatch(path.name, g) for g in args.exclude):
        return "matched by --exclude"
    return None


def _given_definition(args, meshes: list):
    """The species definition to train with: --definition FILE, None for a shipped species
    (train_prior takes its own), else one derived from `meshes` (written once trained)."""
    from fruitmap.species import SPECIES
    from fruitmap.species_definition import read_definition
    from fruitmap.species_derivation import derive_definition

    if args.definition:
        return read_definition(args.definition), False
    if args.species in SPECIES:
        return None, False
    beside = _derived_definition_path(args)
    if beside.exists():
        raise InvalidArgumentError(
            f"{beside} already exists: pass it as --definition {beside} (or remove it to "
            "derive a new one)",
            reason="DEFINITION_EXISTS",
        )
    return derive_definition(args.species, meshes), True


def _derived_definition_path(args) -> Path:
    return Path(args.out).parent / f"{args.species}.yaml"


def run_train(args) -> int:
    import torch

    from fruitmap.priors.augmentation import AugmentationConfig
    from fruitmap.priors.train import TrainingConfig, train_prior

    torch.set_num_threads(args.threads)
    if args.procedural:
        from fruitmap.shapes import generate_fruit

        if not args.count or args.count < 1:
            raise InvalidArgumentError("--procedural needs --count N >= 1", reason="BAD_ARG")
        seeds = range(args.seed_start, args.seed_start + args.count)
        meshes = [generate_fruit(args.procedural, seed) for seed in seeds]
        source = f"procedural {args.procedural} seeds {seeds[0]}..{seeds[-1]}"
    else:
        meshes, source = _load_meshes(args)
    definition, derived = _given_definition(args, meshes)
    overrides = {
        "epochs": args.epochs,
        "shapes_per_batch": args.shapes_per_batch,
        "points_per_shape": args.points_per_shape,
    }
    config = TrainingConfig(seed=args.seed, **{k: v for k, v in overrides.items() if v})
    if args.augment < 0:
        raise InvalidArgumentError("--augment must be >= 0", reason="BAD_ARG")
    augmentation = AugmentationConfig(per_shape=args.augment, seed=args.seed)
    architecture = {
        k: v
        for k, v in {"hidden_width": args.width, "hidden_layers": args.layers}.items()
        if v is not None
    }
    if args.skip is not None:
        architecture["skip_layer"] = args.skip
    prior = train_prior(
        args.species,
        meshes,
        source=source,
        config=config,
        architecture=architecture,
        device=args.device,
        progress=not args.no_progress,
        radius_bound_m=args.radius_bound,
        clamp_distance_m=args.clamp,
        definition=definition,
        augmentation=augmentation if args.augment else None,
    )
    path = prior.save(args.out)
    if derived:
        from fruitmap.species_definition import write_definition

        written = write_definition(prior.definition, _derived_definition_path(args))
        print(
            f"species {args.species!r} is not shipped: wrote the definition derived from the "
            f"meshes' sizes to {written} (also stored in the prior); check it, and pass it as "
            "--definition when training again"
        )
    t = prior.training
    print(
        f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB): {t['shapes']} shapes "
        f"({t['given_shapes']} given), "
        f"{t['epochs']} epochs, final L1 {t['final_l1_mm']:.3f} mm, {t['duration_s']:.0f} s"
    )
    return 0


def _describe(name: str, path: Path) -> dict:
    from fruitmap.priors.prior import ShapePrior

    prior = ShapePrior.load(path)
    t = prior.training
    return {
        "name": name,
        "file": str(path),
        "size_kib": round(path.stat().st_size / 1024, 1),
        "species": prior.species,
        "format_version": prior.format_version,
        "architecture": prior.architecture,
        "parameters": prior.decoder.parameter_count(),
        "latent_size": prior.latent_size,
        "clamp_distance_m": prior.clamp_distance_m,
        "radius_bound_m": prior.radius_bound_m,
        "training": {k: v for k, v in t.items() if k not in ("loss_history", "config")},
    }


def _shape_count(training: dict) -> str:
    """'120 shapes', or '65 shapes (5 given, 12 augmented each)' for an augmented prior."""
    text = f"{training.get('shapes')} shapes"
    augmentation = training.get("augmentation")
    if augmentation and augmentation.get("per_shape"):
        text += (
            f" ({training.get('given_shapes')} given, {augmentation['per_shape']} augmented each)"
        )
    return text


def run_list(args) -> int:
    from fruitmap.priors.prior import shipped_priors

    rows = [_describe(name, path) for name, path in shipped_priors().items()]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        a, t = row["architecture"], row["training"]
        skip = a["skip_layer"] if a["skip_layer"] is not None else "none"
        size = f"{row['size_kib']} KiB"
        print(f"{row['name']}  ({row['file']}, {size}, format v{row['format_version']})")
        print(
            f"  decoder {a['hidden_layers']}x{a['hidden_width']} skip {skip}, "
            f"{row['parameters']} parameters, latent {row['latent_size']}, "
            f"clamp {row['clamp_distance_m']} m, radius bound {row['radius_bound_m']} m"
        )
        print(
            f"  trained on {_shape_count(t)} ({t.get('source')}), "
            f"{t.get('samples_per_shape')} samples/shape, {t.get('epochs')} epochs, "
            f"seed {t.get('seed')}, final L1 {t.get('final_l1_mm', float('nan')):.3f} mm, "
            f"{t.get('duration_s', float('nan')):.0f} s"
        )
    return 0


def _markdown(result: dict) -> str:
    lines = [
        f"Prior `{result['prior']}` ({result['species']}), {result['count']} shapes "
        f"({result['what']}), fit input: {result['fit_input']}",
        "",
        "| shape | chamfer (mm) | precision | recall | F-score@5mm | LM iterations | fit (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in result["shapes"]:
        lines.append(
            f"| {row['name']} | {row['chamfer_mm']:.3f} | {100 * row['precision']:.2f} % | "
            f"{100 * row['recall']:.2f} % | {100 * row['fscore']:.2f} % | {row['iterations']} | "
            f"{row['fit_s']:.2f} |"
        )
    m = result["mean"]
    lines.append(
        f"| **mean** | **{m['chamfer_mm']:.3f}** | {100 * m['precision']:.2f} % | "
        f"{100 * m['recall']:.2f} % | **{100 * m['fscore']:.2f} %** | {m['iterations']:.1f} | "
        f"{m['fit_s']:.2f} |"
    )
    return "\n".join(lines) + "\n"


def run_eval(args) -> int:
    import torch

    from fruitmap.priors.evaluate import (
        FitProtocol,
        evaluate_held_out,
        evaluate_meshes,
    )
    from fruitmap.priors.prior import load_prior

    torch.set_num_threads(args.threads)
    prior = load_prior(args.prior, device=args.device)
    protocol = FitProtocol(surface_only=args.surface_only)
    if not args.mesh_scale > 0.0:
        raise InvalidArgumentError("--mesh-scale must be > 0", reason="BAD_ARG")
    if args.meshes:
        from fruitmap.shapes.scan_import import import_scan

        paths = _mesh_files(args)
        meshes = [import_scan(p, units=args.units, up_axis=args.up_axis) for p in paths]
        for mesh in meshes:
            # The object frame's origin is the box centre, so this keeps the frame.
            mesh.apply_scale(args.mesh_scale)
        result = evaluate_meshes(prior, meshes, [p.name for p in paths], protocol)
        result["what"] = f"meshes from {args.meshes}" + (
            f", scaled by {args.mesh_scale:g}" if args.mesh_scale != 1.0 else ""
        )
    else:
        if args.mesh_scale != 1.0:
            raise InvalidArgumentError("--mesh-scale applies to --meshes only", reason="BAD_ARG")
        if args.count < 1:
            raise InvalidArgumentError("--count must be >= 1", reason="BAD_ARG")
        result = evaluate_held_out(prior, args.count, args.seed_offset, protocol)
        result["what"] = f"procedural, held-out seeds {result['seeds']}"
    result["prior"] = str(args.prior)
    result["fit_input"] = protocol.describe()
    table = _markdown(result)
    print(table, end="")
    if args.json_out:
        Path(args.json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json_out).write_text(json.dumps(result, indent=2))
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(table)
    return 0


def run_loo(args) -> int:
    import torch

    from fruitmap.priors.leave_one_out import LeaveOneOutConfig, leave_one_out, summary_markdown
    from fruitmap.priors.train import TrainingConfig
    from fruitmap.species_definition import read_definition

    torch.set_num_threads(args.threads)
    meshes, names = _usable_meshes(args)  # unusable scans are skipped and named, as in train
    config = LeaveOneOutConfig(
        steps=args.steps,
        augment=tuple(args.augment or (0, 12)),
        partial_cases=args.partial_cases,
        training=TrainingConfig(seed=args.seed),
        architecture={"hidden_width": args.width} if args.width else None,
        device=args.device,
    )
    definition = read_definition(args.definition) if args.definition else None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = leave_one_out(args.species, meshes, names, config, definition=definition, out_dir=out)
    result["command"] = "fruitmap prior loo " + " ".join(
        f"{k}={v}" for k, v in sorted(vars(args).items()) if k != "func"
    )
    (out / "loo.json").write_text(json.dumps(result, indent=2))
    table = summary_markdown(result)
    (out / "loo.md").write_text(table)
    print(table, end="")
    return 0
