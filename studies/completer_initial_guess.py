"""Does a view-based initial scale or centre help where little of the fruit is seen?

Usage: .venv/bin/python studies/completer_initial_guess.py [--species sweet_pepper strawberry]
       [--sets hard,s0,s1000,s2000] [--count 20] [--threads 1]
       [--variants 'box;mask;floor 0.85;mask, floor 0.85;push radius']

Supports decision 032 (docs/decisions/032-view-based-initial-guess-not-adopted.md). The
completer's initial guess (services/completer/initialisation.py) takes the scale from the
box of the cleaned points (the larger of width and height against the prior's mean shape) and
pushes the box centre away from the cameras by half the side extent minus the depth extent.
Under heavy occlusion that box is a piece of the fruit. Each variant here replaces only that
guess, every other step of the completion is the benchmark's (wire-format input, default
parameters); the settings, combinable with commas:
- `box`: the completer's own guess, rebuilt here (it reproduces the default results exactly);
- `mask`: the scale is at least what the widest and tallest fruit mask of any view measures
  (pixel extent x the median fruit depth / focal length): a mask is cut by occluders, but a
  view may see more of the outline than the points' union shows (holes in the depth);
- `floor S`: the scale is at least S (1 = the prior's mean size): the box is a lower bound of
  the fruit's size, and only the rendering terms (background rays) can shrink a fit;
- `push radius`: the centre lies half the guessed width behind the nearest point (along the
  cameras' mean horizontal viewing direction), not half the side extent.
Prints one markdown row per species, set and variant: mean chamfer, F-score@5mm, E_rot,
E_tran, results more than 45 degrees off, and the per-case chamfers.
"""

from __future__ import annotations

import argparse

import numpy as np


def _mask_extent_m(views) -> tuple[float, float]:
    """Largest metric width and height of a fruit mask over the views."""
    width = height = 0.0
    for view in views:
        mask = np.asarray(view.mask, dtype=bool)
        rows, cols = np.nonzero(mask)
        depth = np.asarray(view.depth_m)[mask]
        depth = depth[depth > 0]
        if len(rows) == 0 or len(depth) == 0:
            continue
        z = float(np.median(depth))
        K = np.asarray(view.K)
        width = max(width, (np.ptp(cols) + 1) * z / K[0, 0])
        height = max(height, (np.ptp(rows) + 1) * z / K[1, 1])
    return width, height


def _parse(setting: str) -> dict:
    options: dict = {}
    for part in filter(None, (p.strip() for p in setting.split(","))):
        words = part.split()
        if words[0] == "box":
            continue
        if words[0] == "mask":
            options["mask"] = True
        elif words[0] == "floor":
            options["floor"] = float(words[1])
        elif words == ["push", "radius"]:
            options["push_radius"] = True
        else:
            raise SystemExit(f"unknown setting {part!r}")
    return options


def _variant_guess(options: dict, mask_extent: list):
    """An `initial_guess` with the completer's signature and the variant's scale and centre."""
    from fruitmap.completer import initialisation as init

    def guess(points_world, camera_centres, prior, *, cluster_eps_m=0.01, scale_range=(0.5, 1.25)):
        points = points_world[init.largest_cluster(points_world, cluster_eps_m)]
        view = None
        if len(camera_centres):
            towards = points.mean(axis=0) - np.mean(camera_centres, axis=0)
            towards[2] = 0.0
            if np.linalg.norm(towards) > 1e-6:
                view = towards / np.linalg.norm(towards)
        depth_axis = view if view is not None else np.array([1.0, 0.0, 0.0])
        axes = np.stack([depth_axis, np.cross(init.WORLD_UP, depth_axis), init.WORLD_UP])
        coordinates = points @ axes.T
        low, high = coordinates.min(axis=0), coordinates.max(axis=0)
        extent = high - low
        mean = init.mean_shape_extent(prior)
        scale = max(extent[1] / mean.width_m, extent[2] / mean.height_m)
        if options.get("mask"):
            width, height = mask_extent[0]
            scale = max(scale, width / mean.width_m, height / mean.height_m)
        scale = max(scale, options.get("floor", 0.0))
        scale = float(np.clip(scale, *scale_range))
        centre = 0.5 * (low + high)
        if view is not None:
            if options.get("push_radius"):
                centre[0] = max(centre[0], low[0] + 0.5 * scale * mean.width_m)
            else:
                centre[0] += 0.5 * max(extent[1] - extent[0], 0.0)
        return init.InitialGuess(
            init.pose_at(axes.T @ centre, scale, np.eye(3), mean),
            prior.latent_mean.copy(),
            points,
            view,
        )

    return guess


def main() -> None:
    import torch

    import fruitmap.completer.pipeline as pipeline
    from fruitmap.evaluation.harness import score, wire_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", nargs="+", default=["sweet_pepper", "strawberry"])
    parser.add_argument("--sets", default="hard,s0,s1000,s2000")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--variants", default="box;mask;floor 0.85;mask, floor 0.85")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    mask_extent: list = [(0.0, 0.0)]
    own_initial_guess = pipeline._initial_guess

    def initial_guess_seeing_views(inp, prior, params, bounds, rng):
        mask_extent[0] = _mask_extent_m(inp.views)
        return own_initial_guess(inp, prior, params, bounds, rng)

    pipeline._initial_guess = initial_guess_seeing_views
    print("| species | set | variant | chamfer mm | F@5mm % | E_rot deg | E_tran mm | > 45 deg |")
    print("|---|---|---|---|---|---|---|---|")
    for species in args.species:
        prior = load_prior(species)
        for set_name in args.sets.split(","):
            if set_name == "hard":
                cases = wire_cases(species, args.count, case_set="hard")
            else:
                cases = wire_cases(species, args.count, int(set_name.removeprefix("s")))
            for setting in args.variants.split(";"):
                pipeline.initial_guess = _variant_guess(_parse(setting), mask_extent)
                scores = [score(case, pipeline.complete(case.inp, prior)) for case in cases]
                chamfer = np.array([s.chamfer_mm for s in scores])
                rotation = np.array([s.rotation_error_deg for s in scores])
                print(
                    f"| {species} | {set_name} | {setting} | {chamfer.mean():.2f} | "
                    f"{100 * np.mean([s.fscore for s in scores]):.1f} | {rotation.mean():.1f} | "
                    f"{np.mean([s.translation_error_mm for s in scores]):.1f} | "
                    f"{int(np.sum(rotation > 45.0))} |",
                    flush=True,
                )
                print("<!-- per-case chamfer: " + " ".join(f"{c:.1f}" for c in chamfer) + " -->")


if __name__ == "__main__":
    main()
