"""Which fits should count as explaining a fruit's data equally well, for an honest pose spread?

Usage: .venv/bin/python studies/completer_pose_spread.py [--set hard|standard] [--count 20]

For each case of `fruitmap bench completer` (the given set), the completion runs as at commit
36a7376 (sweet pepper never restarted, no pose-spread refits), and after its first fit eight
more full joint fits are made: from the four 30 deg tilted restart rotations and from four
tilted by 75 deg. Every fit's cost, plausibility and +z axis are recorded. The rules tried
then flag a result as "axis undetermined" when a fit within a cost tolerance of the kept fit
has its axis more than T deg from the kept fit's; the table counts, per rule, the flagged
results among those more than 45 deg off the true axis, 20-45 deg off, and under 20 deg off
(an implausible status counts as flagged, as it is already). Results: decision 027.
"""

from __future__ import annotations

import argparse

import numpy as np


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def _axis(T_world_object) -> np.ndarray:
    from fruitmap.geometry import sim3

    return sim3.split(T_world_object)[1][:, 2]


def record(case_set: str, count: int) -> list[dict]:
    """Every case's result and its nine full fits (the first one and eight from tilted starts)."""
    import torch

    import fruitmap.completer.pipeline as pipeline
    from fruitmap.completer import plausibility
    from fruitmap.completer.parameters import CompletionParams
    from fruitmap.evaluation.harness import wire_cases, with_params
    from fruitmap.priors.prior import load_prior

    torch.set_num_threads(1)
    restart = pipeline._restart
    fits: list = []

    def recording_restart(solver, fit, mesh, fruit, initial, allowed):
        guess, prior = initial.guess, fruit.prior
        starts = pipeline._rotation_starts(guess, prior, 5, 30.0)[1:]
        starts += pipeline._rotation_starts(guess, prior, 5, 75.0)[1:]
        for result in [fit] + [solver.fit(state) for state in starts]:
            T = result.state.T_world_object
            plausible = not plausibility.check(T, fruit.bounds)
            fits.append({"cost": result.cost, "plausible": plausible, "z": _axis(T)})
        return restart(solver, fit, mesh, fruit, initial, allowed)

    pipeline._restart = recording_restart
    rows = []
    for species in ("sweet_pepper", "strawberry"):
        prior = load_prior(species)
        # As at commit 36a7376: the pepper never restarted, no pose-spread refits.
        overrides = {"spread_below_coverage": 0.0}
        if species == "sweet_pepper":
            overrides["restart_below_coverage"] = 0.0
        for case in wire_cases(species, count, case_set=case_set):
            fits.clear()
            result = pipeline.complete(with_params(case.inp, CompletionParams(**overrides)), prior)
            true_z, z = case.T_world_object[:3, 2], _axis(result.T_world_object)
            rows.append(
                {
                    "case": case.name,
                    "seen": case.visibility,
                    "status": result.status.value,
                    "axis_error_deg": _angle_deg(z, true_z),
                    "z": z,
                    "fits": list(fits),
                }
            )
            print(
                f"{case.name} seen {case.visibility:.2f} axis error "
                f"{rows[-1]['axis_error_deg']:.0f} deg, {result.status.value}; fits (cost / "
                "first cost, axis error, ! implausible): "
                + " ".join(
                    f"{f['cost'] / fits[0]['cost']:.2f}/{_angle_deg(f['z'], true_z):.0f}"
                    f"{'' if f['plausible'] else '!'}"
                    for f in fits
                ),
                flush=True,
            )
    return rows


def flagged_counts(rows, starts, tolerance, threshold_deg, implausible_count) -> str:
    bins = {"> 45": [0, 0], "20-45": [0, 0], "< 20": [0, 0]}
    for row in rows:
        # The kept fit: the recorded fit nearest the result (a restarted strawberry keeps one).
        kept = min(row["fits"], key=lambda f: _angle_deg(f["z"], row["z"]))
        equal = [
            f
            for f in (row["fits"][i] for i in starts)
            if (f["plausible"] or implausible_count) and f["cost"] <= (1 + tolerance) * kept["cost"]
        ]
        spread = max([_angle_deg(kept["z"], f["z"]) for f in equal] + [0.0])
        flag = spread > threshold_deg or row["status"] == "implausible"
        error = row["axis_error_deg"]
        key = "> 45" if error > 45 else "20-45" if error >= 20 else "< 20"
        bins[key][0] += flag
        bins[key][1] += 1
    return " | ".join(f"{flagged}/{total}" for flagged, total in bins.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="hard", choices=("hard", "standard"))
    parser.add_argument("--count", type=int, default=20)
    args = parser.parse_args()
    rows = record(args.set, args.count)
    print("\n| starts | implausible fits count | cost tolerance | T (deg) | flagged: > 45 deg off "
          "| 20-45 | < 20 |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    rings = {"30 deg": range(5), "30 and 75 deg": range(9)}
    for ring, starts in rings.items():
        for implausible_count in (False, True):
            for tolerance in (0.05, 0.10, 0.20):
                for threshold in (20.0, 30.0):
                    counts = flagged_counts(rows, starts, tolerance, threshold, implausible_count)
                    print(
                        f"| {ring} | {'yes' if implausible_count else 'no'} | {tolerance:.2f} "
                        f"| {threshold:.0f} | {counts} |"
                    )


if __name__ == "__main__":
    main()
