"""How far from its threshold is each completion assertion of the test suite?

Usage: .venv/bin/python studies/completion_test_margins.py [--seeds 10] [--threads 1]

A test that asserts the outcome of one fit holds on every machine only if the outcome does not
hinge on rounding. Changing the fit's seed (which pixels are sampled, which points are kept)
perturbs a fit far more than another CPU's rounding does, so an assertion that holds for every
seed of 0..N-1 has a margin that rounding cannot cross; one that fails for some seed is a
chaotic case and belongs in a benchmark with its rate. Supports decision 001
(docs/decisions/001-portable-tests.md).

Prints, per scenario of the suite, each asserted quantity's minimum and maximum over the seeds
and how many seeds broke the assertion.
"""

from __future__ import annotations

import argparse

import numpy as np


def _scenarios():
    """(name, species, input builder, {quantity: (threshold test, label)}) for each scenario."""
    import trimesh

    from fruitmap.evaluation.camera_error import with_camera_error
    from fruitmap.evaluation.harness import as_sent as wire
    from fruitmap.evaluation.partial_fruit_cases import make_case

    capsule = trimesh.creation.capsule(height=0.16, radius=0.02, count=[16, 16])
    capsule.apply_translation(-0.5 * capsule.bounds.sum(axis=0))
    mostly_unseen = make_case("strawberry", 0, count=20, first=2000)
    drift = make_case("strawberry", 5, 12)
    return [
        ("mostly unseen strawberry 2000", mostly_unseen, wire(mostly_unseen.inp)),
        ("capsule given to the pepper prior", None, wire(make_case(
            "sweet_pepper", 8, 10, shape=capsule, shape_source="capsule").inp)),
        ("strawberry 5/12, exact cameras", drift, wire(drift.inp)),
        ("strawberry 5/12, 5 mm camera error", drift,
         wire(with_camera_error(drift.inp, 0.005, drift.seed))),
        ("benchmark pepper 10/20", (good := make_case("sweet_pepper", 10, 20)), wire(good.inp)),
    ]  # fmt: skip


def main() -> None:
    import torch

    from fruitmap.completer.parameters import CompletionParams
    from fruitmap.completer.pipeline import complete
    from fruitmap.evaluation.harness import score, with_params
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    rows = []
    for name, case, inp in _scenarios():
        prior = load_prior(inp.species)
        values: dict[str, list[float]] = {}
        for seed in range(args.seeds):
            for restarts in (False, True):
                params = CompletionParams(seed=seed)
                if not restarts:
                    params = params.updated(restart_below_coverage=0.0)
                result = complete(with_params(inp, params), prior)
                tag = "restarted" if restarts else "single"
                got = {
                    f"{tag} implausible": float(result.status.value == "implausible"),
                    f"{tag} converged status": float(result.status.value == "converged"),
                    f"{tag} observed": result.observed_fraction,
                    f"{tag} contradicted": result.contradicted_fraction,
                    f"{tag} points contradicted": result.points_contradicted_fraction,
                    f"{tag} excess": result.contradicted_fraction
                    - result.points_contradicted_fraction,
                    f"{tag} iterations": float(result.iterations),
                    f"{tag} cost": float(sum(result.term_costs.values())),
                }
                if case is not None:
                    scored = score(case, result)
                    got[f"{tag} E_rot deg"] = scored.rotation_error_deg
                    got[f"{tag} chamfer mm"] = scored.chamfer_mm
                for key, value in got.items():
                    values.setdefault(key, []).append(value)
            print(f"{name}: seed {seed} done", flush=True)
        rows.append((name, values))

    print("\n| scenario | quantity | min | median | max |\n| --- | --- | --- | --- | --- |")
    for name, values in rows:
        for key, series in values.items():
            array = np.asarray(series)
            print(
                f"| {name} | {key} | {array.min():.4g} | {np.median(array):.4g} | "
                f"{array.max():.4g} |"
            )


if __name__ == "__main__":
    main()
