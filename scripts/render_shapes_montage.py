"""Render montages of the procedural species and of the real scans in their object frame.

    .venv/bin/python scripts/render_shapes_montage.py [--scans DIR] [--out docs/images]

Writes shapes_montage.png (8 peppers and 8 strawberries, held-out seeds, side view and view from
above, all of a species at one scale) and scans_canonical.png (each scan after import_scan,
side view: +z up). CPU only (Open3D ray casting), no display needed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from fruitmap.shapes import generate_fruit
from fruitmap.shapes.render import render_mesh
from fruitmap.shapes.scan_import import import_scan_folder
from fruitmap.species import HELD_OUT_SEEDS, species_info

COLORS = {"sweet_pepper": (0.85, 0.15, 0.08), "strawberry": (0.9, 0.1, 0.25)}
ROOT = Path(__file__).resolve().parents[1]


def render_species_montage(out: Path, n: int = 8) -> None:
    fig, axes = plt.subplots(4, n, figsize=(2 * n, 8.6))
    for row, species in enumerate(COLORS):
        half_width_m = 0.85 * species_info(species).radius_bound_m
        for col in range(n):
            seed = HELD_OUT_SEEDS.start + col
            mesh = generate_fruit(species, seed)
            for k, elevation in enumerate((10.0, 75.0)):
                ax = axes[2 * row + k, col]
                ax.imshow(
                    render_mesh(
                        mesh,
                        elevation_deg=elevation,
                        azimuth_deg=30.0,
                        color=COLORS[species],
                        half_width_m=half_width_m,
                    )
                )
                ax.axis("off")
            axes[2 * row, col].set_title(
                f"{species} {seed}\n{mesh.extents[2] * 1e3:.0f} mm tall", fontsize=8
            )
    fig.suptitle("Procedural species (held-out seeds): side view, and from above (+z)")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def render_scans(scans: Path, out: Path) -> None:
    imported = import_scan_folder(scans)
    fig, axes = plt.subplots(2, len(imported), figsize=(2 * len(imported), 4.6))
    for col, (path, mesh) in enumerate(imported):
        info = mesh.metadata["scan_import"]
        for k, elevation in enumerate((10.0, 75.0)):
            axes[k, col].imshow(
                render_mesh(mesh, elevation_deg=elevation, color=(0.7, 0.5, 0.2), half_width_m=0.1)
            )
            axes[k, col].axis("off")
        name = path.stem.removeprefix("ycb_").removesuffix("_google16k")
        axes[0, col].set_title(
            f"{name}\n{info['axis_source']} {info['axis_confidence']:.3f}", fontsize=8
        )
    fig.suptitle("Real scans after import_scan (object frame, +z up; axis rule and confidence)")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=Path, default=ROOT / "data" / "scans")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    render_species_montage(args.out / "shapes_montage.png")
    render_scans(args.scans, args.out / "scans_canonical.png")
    print(f"wrote {args.out / 'shapes_montage.png'} and {args.out / 'scans_canonical.png'}")


if __name__ == "__main__":
    main()
