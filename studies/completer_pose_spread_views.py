"""Does the pose spread grow when views are removed?

Usage: .venv/bin/python studies/completer_pose_spread_views.py [--cases 8] [--seeds 3]

For benchmark cases 0..cases-1 of each species (`fruitmap bench completer`'s standard set) and
fit seeds 0..seeds-1, each fruit is completed with all its views and with the first view only,
the spread refits forced on (`spread_below_coverage = 1`), and the axis spread printed
(degrees / fits it spans). The summary line gives the median and mean spread and how many
completions came out with the axis undetermined (> 30 deg), with all views and with one.
Results: decision 027.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np


def main() -> None:
    import torch

    from fruitmap.completer.pipeline import complete
    from fruitmap.completer.types import CompletionParams
    from fruitmap.evaluation.harness import wire_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=8)
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    spreads: dict[str, list[float]] = {"all views": [], "one view": []}
    for species in ("sweet_pepper", "strawberry"):
        prior = load_prior(species)
        for case in wire_cases(species, 20)[: args.cases]:
            cells = []
            for label, views in (("all views", case.inp.views), ("one view", case.inp.views[:1])):
                for seed in range(args.seeds):
                    params = CompletionParams(spread_below_coverage=1.0, seed=seed)
                    inp = dataclasses.replace(case.inp, views=views, params=params)
                    spread = complete(inp, prior).pose_spread
                    spreads[label].append(spread.axis_spread_deg)
                    cells.append(
                        f"{len(views)}v s{seed}: {spread.axis_spread_deg:.0f}/{spread.fits}"
                    )
            print(f"{case.name} seen {case.visibility:.2f}: {', '.join(cells)}", flush=True)
    for label, values in spreads.items():
        values = np.asarray(values)
        print(
            f"{label}: median {np.median(values):.1f} deg, mean {values.mean():.1f} deg, "
            f"axis undetermined {(values > 30).sum()} of {len(values)}"
        )


if __name__ == "__main__":
    main()
