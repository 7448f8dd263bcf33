"""How well can the shape prior pin a fruit's +z axis at all? Fits to complete, clean surfaces.

Usage: .venv/bin/python studies/completer_rotation_floor.py [--count 20] [--threads 2]

Supports decision 019 (docs/decisions/019-procedural-bend-is-a-bow.md). For the `fruitmap bench
completer` cases, the completer (default parameters, points only: no views) is given 2000 points
sampled from the WHOLE true surface at the true pose, without noise or occlusion. What remains
of the rotation error is the prior's own ambiguity. Prints, per species, the mean (median)
E_rot, chamfer and F-score@5mm against the true shape, and the E_rot of every case.
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    import torch

    from fruitmap.completer.pipeline import complete
    from fruitmap.completer.types import CompletionInput
    from fruitmap.evaluation.harness import score
    from fruitmap.evaluation.metrics import sample_surface
    from fruitmap.evaluation.partial_fruit_cases import partial_fruit_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--species", nargs="+", default=["sweet_pepper", "strawberry"])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print("| species | E_rot deg | chamfer mm | F@5mm % | E_rot per case (deg) |")
    print("|---|---|---|---|---|")
    for species in args.species:
        prior = load_prior(species)
        rows = []
        for case in partial_fruit_cases(species, args.count):
            points = sample_surface(case.mesh_world, 2000, np.random.default_rng(0))
            s = score(case, complete(CompletionInput(species, points), prior))
            rows.append((s.rotation_error_deg, s.chamfer_mm, 100 * s.fscore))
        a = np.array(rows)
        cells = " | ".join(f"{a[:, i].mean():.2f} ({np.median(a[:, i]):.2f})" for i in range(3))
        per_case = " ".join(f"{r:.0f}" for r in a[:, 0])
        print(f"| {species} | {cells} | {per_case} |", flush=True)


if __name__ == "__main__":
    main()
