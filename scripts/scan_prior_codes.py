"""Scan prior sanity numbers for docs/priors.md: how well a prior's own training codes
reproduce its training scans (capacity, no fit), and how far the mean code is from a held-out scan
(the starting point of the fit).

Usage: .venv/bin/python scripts/scan_prior_codes.py PRIOR.pt SCANS_DIR HELD_OUT_FILE_NAME
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from fruitmap.evaluation.metrics import shape_metrics
from fruitmap.priors.evaluate import mesh_resolution_m
from fruitmap.priors.meshing import mesh_from_latent
from fruitmap.priors.prior import ShapePrior
from fruitmap.shapes.scan_import import import_scan


def main(prior_path: str, scans: str, held_out: str) -> None:
    torch.set_num_threads(1)
    prior = ShapePrior.load(prior_path)
    resolution = mesh_resolution_m(prior)
    # The source string lists the training files in training order (see fruitmap.cli.prior).
    names = [name.strip() for name in prior.training["source"].split(":", 1)[1].split(",")]
    for index, name in enumerate(names):
        truth = import_scan(Path(scans) / name)
        mesh = mesh_from_latent(prior, prior.training_latents[index], resolution)
        m = shape_metrics(mesh, truth, rng=np.random.default_rng(index))
        print(f"training code of {name}: {m['chamfer_mm']:.3f} mm, F {100 * m['fscore']:.2f} %")
    truth = import_scan(Path(scans) / held_out)
    mesh = mesh_from_latent(prior, prior.latent_mean, resolution)
    m = shape_metrics(mesh, truth, rng=np.random.default_rng(0))
    print(f"mean code vs {held_out}: {m['chamfer_mm']:.3f} mm, F {100 * m['fscore']:.2f} %")


if __name__ == "__main__":
    main(*sys.argv[1:4])
