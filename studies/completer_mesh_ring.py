"""Meshing's ring cells by distance: decoder queries and identity with the dense grid.

Usage: .venv/bin/python studies/completer_mesh_ring.py [--count 12]

Supports decision 029 (docs/decisions/029-mesh-ring-by-distance.md). Latents: the completions
of the first `count` cases of the standard and the hard benchmark set, the mean shape and every
10th training shape. Each is meshed at the species' resolution on the dense grid and coarse to
fine with `meshing.LIPSCHITZ_FACTOR` at inf (the whole ring refined), 1/0.9 and 1.0; one row per
(species, factor): median and largest decoder queries, and the latents whose mesh differs from
the dense grid's (vertex count, or any vertex by more than 5e-8 m: marching cubes returns float32
vertices in the grid's own frame, whose rounding, ~1e-8 m here, depends on where the grid starts),
and the largest vertex difference of the others.
"""

from __future__ import annotations

import argparse

import numpy as np

FACTORS = {"inf (whole ring)": np.inf, "1/0.9": 1.0 / 0.9, "1.0": 1.0}


def main() -> None:
    import torch

    from fruitmap.completer import meshing
    from fruitmap.completer.decoder_work import counting
    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import wire_cases
    from fruitmap.priors.prior import load_prior
    from fruitmap.species import species_info

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=12)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(
        "| species | factor | latents | median queries | largest | differ from dense "
        "| largest vertex difference m |"
    )
    print("|---|---|---|---|---|---|---|")
    for species in ("sweet_pepper", "strawberry"):
        prior = load_prior(species)
        resolution = species_info(species).mesh_resolution_m
        latents = [prior.latent_mean, *prior.training_latents[::10]]
        for case_set in ("standard", "hard"):
            for case in wire_cases(species, args.count, 0, case_set=case_set):
                latents.append(complete(case.inp, prior).latent)
        grid = dict(
            radius_m=prior.radius_bound_m,
            clamp_m=prior.clamp_distance_m,
            resolution_m=resolution,
        )
        dense = [meshing.mesh_from_sdf(prior.decoder, z, coarse_factor=1, **grid) for z in latents]
        for name, factor in FACTORS.items():
            meshing.LIPSCHITZ_FACTOR = factor
            queries, differ, largest = [], 0, 0.0
            for z, reference in zip(latents, dense, strict=True):
                with counting() as work:
                    mesh = meshing.mesh_from_sdf(prior.decoder, z, **grid)
                queries.append(work.forward_points)
                if len(mesh.vertices) != len(reference.vertices):
                    differ += 1
                    continue
                gap = np.abs(np.sort(mesh.vertices, axis=0) - np.sort(reference.vertices, axis=0))
                differ += bool(gap.max() > 5e-8)
                largest = max(largest, float(gap.max()))
            print(
                f"| {species} | {name} | {len(latents)} | {np.median(queries) / 1000:.1f}k "
                f"| {max(queries) / 1000:.1f}k | {differ} | {largest:.1e} |",
                flush=True,
            )
        meshing.LIPSCHITZ_FACTOR = 1.0 / 0.9


if __name__ == "__main__":
    main()
