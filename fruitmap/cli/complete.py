"""`fruitmap complete`: complete one fruit from its points (and views), in-process or remotely.

Writes DIR/mesh.ply (world frame, metres) and DIR/result.json (design brief Sec. 2): species,
T_world_object (4x4 row-major Sim(3), rotation block = scale x R), scale, latent, iterations,
converged, time_s, plus status, status_message, term_costs, cost_history, timings, the observed
and contradicted fractions, the fruit's `size` (height, equatorial diameter, volume, mass),
the number of points and views, `server` / `device`, and the
`parameters` used (`--preset`, overrides, and the species' defaults for the rest); the keys are
listed in docs/completer.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "complete",
        help="complete one fruit's shape and 7-DoF pose",
        description="Fit the species' shape prior and a Sim(3) pose to one fruit's points "
        "(and, with --views, the depth and masks of the frames that saw it).",
    )
    parser.add_argument("--points", required=True, help="PLY of the fruit's points (world, m)")
    parser.add_argument("--views", metavar="SEQ", help="sequence folder with the fruit's frames")
    parser.add_argument(
        "--instance", type=int, help="instance id of the fruit in SEQ's masks (with --views)"
    )
    parser.add_argument("--species", required=True, help="e.g. sweet_pepper or strawberry")
    parser.add_argument("--out", required=True, help="output folder (mesh.ply, result.json)")
    parser.add_argument("--server", help="completer HOST:PORT[,HOST:PORT...]; default in-process")
    parser.add_argument("--device", default="cpu", help="torch device in-process: cpu or cuda")
    parser.add_argument("--torch-threads", type=int, default=2, help="in-process torch threads")
    parser.add_argument(
        "--prior",
        help="prior file to use in-process instead of the shipped one (with --server: only its "
        "species definition, for result.json's parameters)",
    )
    parser.add_argument("--max-views", type=int, default=5, help="views kept (largest masks)")
    parser.add_argument(
        "--groundtruth-ids",
        action="store_true",
        help="--instance is a TRUE fruit id, mapped to per-frame labels by SEQ's ground truth",
    )
    parser.add_argument(
        "--tracking",
        metavar="RUN/tracking.json",
        help="--instance is a MAP fruit id of a `fruitmap run` of SEQ; its tracking.json says "
        "which label it had in each frame",
    )
    parser.add_argument(
        "--preset",
        choices=("default", "paper"),
        default="default",
        help="parameter set: default, or paper (the paper's 300 + 300 pixels, 30 samples per "
        "ray and latent weight 0.0005: slower on a CPU, docs/completer.md)",
    )
    parser.add_argument("--max-iterations", type=int, help="LM iteration cap (default 50)")
    parser.add_argument("--mesh-resolution-m", type=float, help="marching-cubes step (m)")
    for term in ("surface", "depth", "mask", "latent"):
        parser.add_argument(
            f"--no-{term}-term",
            action="store_true",
            help=f"switch the {term} term off (ablation)",
        )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override any completion parameter of the API (repeatable), e.g. "
        "restart_below_coverage=0 or max_contradicted_excess=1; range-checked as a gRPC "
        "request is (docs/api.md)",
    )
    parser.add_argument("--timeout-s", type=float, default=120.0, help="remote call deadline")
    from fruitmap.cli.client_options import add_client_security_arguments

    add_client_security_arguments(parser, server="--server")
    parser.set_defaults(func=run)


def parse_param(text: str) -> tuple[str, float | int | bool]:
    """`NAME=VALUE` of `--param` as (name, typed value); unknown names and bad values are
    InvalidArgumentError (BAD_ARG). Ranges are checked with the others (BAD_PARAMETER)."""
    from fruitmap.completer.request_codec import OVERRIDABLE_PARAMETERS
    from fruitmap.errors import InvalidArgumentError

    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    kind = OVERRIDABLE_PARAMETERS.get(name)
    if not sep or kind is None:
        raise InvalidArgumentError(
            f"--param {text!r}: expected NAME=VALUE with NAME one of "
            f"{', '.join(sorted(OVERRIDABLE_PARAMETERS))}",
            reason="BAD_ARG",
        )
    try:
        if kind is bool:
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return name, value.lower() in ("true", "1")
        return name, kind(value)
    except ValueError:
        raise InvalidArgumentError(
            f"--param {text!r}: {value!r} is not a {kind.__name__}", reason="BAD_ARG"
        ) from None


def read_points(path: str | Path) -> np.ndarray:
    """(N, 3) float64 points of a PLY (a point cloud, or a mesh's vertices)."""
    import trimesh

    from fruitmap.errors import InvalidArgumentError, NotFoundError

    path = Path(path)
    if not path.is_file():
        raise NotFoundError(f"points file {path} does not exist", reason="FILE_NOT_FOUND")
    try:
        geometry = trimesh.load(path, process=False)
    except Exception as error:
        raise InvalidArgumentError(
            f"{path}: not a readable PLY ({error})", reason="BAD_PLY"
        ) from None
    vertices = getattr(geometry, "vertices", None)
    if vertices is None:
        raise InvalidArgumentError(f"{path}: holds no points", reason="BAD_PLY")
    return np.asarray(vertices, dtype=np.float64).reshape(-1, 3)


def _params(args):
    """The request's parameters: the preset, then the flags, then `--param` (which wins)."""
    from fruitmap.completer.parameters import PRESETS, checked_params

    overrides = PRESETS[args.preset].overrides()
    if args.max_iterations is not None:
        overrides["max_iterations"] = args.max_iterations
    if args.mesh_resolution_m is not None:
        overrides["mesh_resolution_m"] = args.mesh_resolution_m
    for term in ("surface", "depth", "mask", "latent"):
        if getattr(args, f"no_{term}_term"):
            overrides[f"use_{term}_term"] = False
    overrides.update(parse_param(text) for text in args.param)
    return checked_params(overrides)


def build_input(args):
    """The CompletionInput of the command line, validated like a gRPC request."""
    from fruitmap.completer.request_codec import input_from_request, request_from_input
    from fruitmap.completer.types import CompletionInput
    from fruitmap.errors import InvalidArgumentError
    from fruitmap.view_crops import views_from_sequence

    views = []
    if args.views:
        if args.instance is None:
            raise InvalidArgumentError("--views needs --instance ID", reason="BAD_ARG")
        if args.tracking and args.groundtruth_ids:
            raise InvalidArgumentError(
                "--tracking and --groundtruth-ids each say what --instance is: give one",
                reason="BAD_ARG",
            )
        views = views_from_sequence(
            args.views,
            args.instance,
            max_views=args.max_views,
            use_groundtruth_ids=args.groundtruth_ids,
            tracking_file=args.tracking,
        )
    inp = CompletionInput(
        species=args.species,
        points_world=read_points(args.points),
        views=views,
        params=_params(args),
    )
    # Through the wire format and back: the same checks, and the same millimetre depth, as a
    # server would apply, so in-process and remote completions see identical inputs.
    return input_from_request(request_from_input(inp))


def _in_process_completer(args, species: str):
    """complete(inp) with the prior loaded (outside the timed call: loading is not completing)."""
    import torch

    from fruitmap.completer.pipeline import complete
    from fruitmap.priors.prior import check_species, load_prior

    torch.set_num_threads(args.torch_threads)
    prior = load_prior(args.prior or species, device=args.device)
    check_species(prior, species, f"--prior {args.prior}")
    # The prior file's own species definition (a species fruitmap does not ship has only it).
    args.species_definition = prior.definition
    return lambda inp: complete(inp, prior, device=args.device)


def _remote_completer(args):
    from fruitmap.cli.client_options import client_security_from_args
    from fruitmap.clients.completer_client import CompleterClient

    security = client_security_from_args(args)
    client = CompleterClient(args.server, timeout_s=args.timeout_s, security=security)
    return client.complete, client.close


def result_json(
    result, *, time_s: float, server: str | None, device: str, inp, definition=None
) -> dict:
    """The result.json document of one completion; `definition`: the species definition it
    used (default the shipped one of its species)."""
    from fruitmap.completer.pose_spread import pose_spread_json
    from fruitmap.geometry.fruit_size import size_json

    return {
        "species": result.species,
        "T_world_object": np.asarray(result.T_world_object, dtype=float).tolist(),
        "scale": float(result.scale),
        "latent": np.asarray(result.latent, dtype=float).tolist(),
        "iterations": int(result.iterations),
        "converged": bool(result.converged),
        "time_s": float(time_s),
        "status": result.status.value,
        "status_message": result.status_message,
        "term_costs": {k: float(v) for k, v in result.term_costs.items()},
        "cost_history": [float(c) for c in result.cost_history],
        "timings": {k: float(v) for k, v in result.timings.items()},
        "observed_fraction": float(result.observed_fraction),
        "contradicted_fraction": float(result.contradicted_fraction),
        "points_contradicted_fraction": float(result.points_contradicted_fraction),
        # Height, equatorial diameter, volume, mass (docs/completer.md, "Fruit size").
        "size": size_json(result.size),
        # Axis and centre spread of the equally good fits (docs/completer.md, "Pose spread").
        "pose_spread": pose_spread_json(result.pose_spread),
        "points": len(inp.points_world),
        "views": len(inp.views),
        "server": server,
        "device": None if server else device,
        # What the completion used, with the species' defaults filled in for unset fields (a
        # remote worker of the same version applies the same values).
        "parameters": _parameters_used(inp, definition),
    }


def _parameters_used(inp, definition) -> dict:
    """Every parameter the completion used; only the request's own settings when the species'
    definition is not known here (a remote worker's prior of a species fruitmap does not ship:
    pass its file as --prior too to record them all)."""
    from fruitmap.completer.pipeline import resolved_params
    from fruitmap.species import SPECIES

    definition = definition or SPECIES.get(inp.species)
    if definition is None:
        return inp.params.overrides()
    return resolved_params(inp.species, inp.params, definition).model_dump()


def _remote_definition(args, species: str):
    """The species definition of --prior FILE when given beside --server (for result.json)."""
    from fruitmap.priors.prior import ShapePrior, check_species

    if not args.prior:
        return None
    return check_species(ShapePrior.load(args.prior), species, f"--prior {args.prior}").definition


def run(args: argparse.Namespace) -> int:
    from fruitmap.completer.request_codec import mesh_ply_bytes

    inp = build_input(args)
    close = None
    if args.server:
        run_completion, close = _remote_completer(args)
        args.species_definition = _remote_definition(args, inp.species)
    else:
        run_completion = _in_process_completer(args, inp.species)
    try:
        start = time.perf_counter()  # the completion (or its round trip) only
        result = run_completion(inp)
        time_s = time.perf_counter() - start
    finally:
        if close is not None:
            close()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mesh.ply").write_bytes(mesh_ply_bytes(result.vertices_world, result.faces))
    document = result_json(
        result,
        time_s=time_s,
        server=args.server,
        device=args.device,
        inp=inp,
        definition=getattr(args, "species_definition", None),
    )
    (out / "result.json").write_text(json.dumps(document, indent=2) + "\n")
    size = result.size
    diameter = "" if size is None else f", diameter {1000 * size.equatorial_diameter_m:.1f} mm"
    print(
        f"{result.species}: scale {result.scale:.3f}{diameter}, {result.iterations} iterations, "
        f"{result.status.value}, {time_s:.2f} s -> {out / 'mesh.ply'}, {out / 'result.json'}"
    )
    return 0
