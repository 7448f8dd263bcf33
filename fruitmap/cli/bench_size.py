"""`fruitmap bench size`: equatorial diameter from partial views against the true diameter.

For each species, fixed partially seen fruits (fruitmap.evaluation.size_benchmark: 1 and 5
views, 30-90 % of the visible side unoccluded, the synthetic sequences' depth noise) are
completed in-process, and the completed fruit's equatorial diameter is compared with the true
one, beside two naive estimates (least-squares sphere through the points; mask width x depth /
f). True shapes are held-out procedural fruit (scene seeds, never training seeds) or, with
--meshes, the scans of a folder. Writes OUT/size.json (every case) and OUT/size.md (the table).
"""

from __future__ import annotations

import json
from pathlib import Path

from fruitmap.cli.bench import add_bench_parser

SUMMARY = "equatorial diameter from partial views: completion against naive estimates"


def register(subparsers) -> None:
    parser = add_bench_parser(subparsers, "size", SUMMARY, __doc__)
    parser.add_argument("--species", action="append", help="species (default: the shipped ones)")
    parser.add_argument("--prior", action="append", default=[], help="prior file for its species")
    parser.add_argument("--count", type=int, default=12, help="cases per species and view count")
    parser.add_argument(
        "--views", type=int, action="append", help="views per case (repeatable; default 1 and 5)"
    )
    parser.add_argument("--meshes", metavar="DIR", help="true shapes from these scans instead")
    parser.add_argument("--include", action="append", help="glob on file names (repeatable)")
    parser.add_argument("--exclude", action="append", help="glob on file names (repeatable)")
    parser.add_argument("--units", default="auto", help="scan units (auto, m, mm)")
    parser.add_argument("--up-axis", help="scan axis to the peduncle (default: automatic)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    parser.add_argument("--out", default="out/bench/size", help="output folder")
    parser.set_defaults(func=run)


def run(args) -> int:
    import torch

    from fruitmap.errors import InvalidArgumentError
    from fruitmap.evaluation.size_benchmark import VIEW_COUNTS, markdown, rows_json, size_cases
    from fruitmap.priors.prior import load_prior
    from fruitmap.species import SPECIES

    torch.set_num_threads(args.threads)
    if args.count < 1 or any(views < 1 for views in args.views or ()):
        raise InvalidArgumentError("--count and --views must be >= 1", reason="BAD_ARG")
    given = {
        prior.species: prior for prior in (load_prior(p, device=args.device) for p in args.prior)
    }
    species = args.species or (list(given) if given else list(SPECIES))
    unused = sorted(set(given) - set(species))
    if unused:
        raise InvalidArgumentError(
            f"--prior of {', '.join(unused)}, which --species does not name", reason="BAD_ARG"
        )
    shapes = _shapes(args) if args.meshes else None
    rows = []
    for name in species:
        prior = given.get(name) or load_prior(name, device=args.device)
        for views in args.views or VIEW_COUNTS:
            rows += size_cases(
                prior, args.count, views=views, shapes=shapes, device=args.device, progress=print
            )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown(rows)
    command = "fruitmap bench size " + " ".join(
        f"{k}={v}" for k, v in sorted(vars(args).items()) if k != "func"
    )
    (out / "size.json").write_text(
        json.dumps({"command": command, "cases": rows_json(rows)}, indent=2)
    )
    (out / "size.md").write_text(table)
    print(table, end="")
    return 0


def _shapes(args):
    """(mesh, file name) of the usable scans of --meshes (the others skipped and named, as in
    `prior train`)."""
    from fruitmap.cli.prior import _usable_meshes

    meshes, names = _usable_meshes(args)
    return list(zip(meshes, names, strict=True))
