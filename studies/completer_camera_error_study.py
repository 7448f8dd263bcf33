"""Does the "mesh the views rule out" check survive camera pose errors? The study behind its rule.

Usage: .venv/bin/python studies/completer_camera_error_study.py --species strawberry
       [--count 20] [--errors-mm 0,3,5,10] [--fruit-meshes DIR [--mesh-scale 0.5]]

Supports decision 016 (docs/decisions/016-contradicted-excess.md). For every `fruitmap bench
completer` case (or, with --fruit-meshes, the cases around those meshes, as `bench completer
--fruit-meshes` builds them): each view's camera is moved by the given distance in a seeded
random direction, the points are fused again with the moved poses (as a mapper using those
poses would), and the fruit is completed (wire-format input, default parameters). Per error,
prints the median and largest contradicted fraction of the meshes and of the points, the
largest excess (mesh minus points), the mean chamfer, and how many fits each rule flags:
"mesh > 0.2" (the first rule) and "mesh - points > 0.15" (the default), with the chamfers of
the flagged fits.
"""

from __future__ import annotations

import argparse


def main() -> None:
    import numpy as np
    import torch

    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.camera_error import with_camera_error
    from fruitmap.evaluation.harness import as_sent, score
    from fruitmap.evaluation.partial_fruit_cases import given_shapes, partial_fruit_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--species", default="strawberry")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--errors-mm", default="0,3,5,10")
    parser.add_argument("--fruit-meshes")
    parser.add_argument("--mesh-scale", type=float, default=1.0)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    shapes = given_shapes(args.fruit_meshes, args.mesh_scale) if args.fruit_meshes else None
    prior = load_prior(args.species)
    # Not the wire cases: the camera error moves the views before they are sent.
    cases = partial_fruit_cases(args.species, args.count, 0, shapes)
    print(
        "| error mm | mesh median / max | points median / max | excess max | chamfer mm "
        "| flagged by mesh > 0.2 | flagged by excess > 0.15 |"
    )
    print("|---|---|---|---|---|---|---|")
    for error_mm in (float(e) for e in args.errors_mm.split(",")):
        mesh, points, chamfer = [], [], []
        for case in cases:
            moved = with_camera_error(case.inp, error_mm / 1000.0, case.seed)
            result = complete(as_sent(moved), prior)
            mesh.append(result.contradicted_fraction)
            points.append(result.points_contradicted_fraction)
            chamfer.append(score(case, result).chamfer_mm)
        mesh, points, chamfer = np.array(mesh), np.array(points), np.array(chamfer)
        first, default = mesh > 0.2, mesh - points > 0.15

        def flagged(rule, chamfer=chamfer):
            return f"{rule.sum()}/{len(rule)} {np.round(chamfer[rule], 1).tolist()}"

        print(
            f"| {error_mm:g} | {np.median(mesh):.3f} / {mesh.max():.3f} "
            f"| {np.median(points):.3f} / {points.max():.3f} | {np.max(mesh - points):.3f} "
            f"| {chamfer.mean():.2f} | {flagged(first)} | {flagged(default)} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
