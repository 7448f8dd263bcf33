"""How often the automatic up-axis rule of scan import finds +z of a randomly rotated fruit.

    .venv/bin/python studies/measure_scan_axis.py [--count 100]

Supports decision 022 (docs/decisions/022-scan-up-axis-rule.md). Procedural fruits with
held-out seeds, each rotated by a random rotation (seeded) and shifted, then `find_scan_frame`
without an up axis; prints the angle between the found and the true +z.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial.transform import Rotation

from fruitmap.shapes import generate_fruit
from fruitmap.shapes.scan_frame import AMBIGUOUS_AXIS_CONFIDENCE, find_scan_frame
from fruitmap.species import HELD_OUT_SEEDS


def axis_errors_deg(species: str, count: int) -> tuple[np.ndarray, np.ndarray]:
    errors, confidences = [], []
    for seed in HELD_OUT_SEEDS[:count]:
        mesh = generate_fruit(species, seed)
        T_scan_object = np.eye(4)
        T_scan_object[:3, :3] = Rotation.random(random_state=seed).as_matrix()
        T_scan_object[:3, 3] = [0.1, -0.2, 0.3]
        mesh.apply_transform(T_scan_object)
        frame = find_scan_frame(mesh)
        up_in_object = T_scan_object[:3, :3].T @ frame.T_object_scan[2, :3]
        errors.append(np.degrees(np.arccos(np.clip(up_in_object[2], -1.0, 1.0))))
        confidences.append(frame.axis_confidence)
    return np.array(errors), np.array(confidences)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=100)
    args = parser.parse_args()
    print(
        "| species | fruits | median error | within 15° | within 30° | flipped (> 150°) "
        "| flagged ambiguous |"
    )
    print("|---|---|---|---|---|---|---|")
    for species in ("sweet_pepper", "strawberry"):
        errors, confidences = axis_errors_deg(species, args.count)
        print(
            f"| {species} | {len(errors)} | {np.median(errors):.1f}° "
            f"| {np.mean(errors < 15) * 100:.0f} % | {np.mean(errors < 30) * 100:.0f} % "
            f"| {np.mean(errors > 150) * 100:.0f} % "
            f"| {np.mean(confidences < AMBIGUOUS_AXIS_CONFIDENCE) * 100:.0f} % |"
        )


if __name__ == "__main__":
    main()
