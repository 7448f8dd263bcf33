"""More training shapes from a few scans: smooth deformations and mixtures of their SDFs.

A handful of scans cannot span a 32-dimensional shape space: a prior trained on them fits the
training fruit and little else. Each new shape here is one of the given meshes (object frame,
metres, watertight) changed in ways real fruit of a species vary:

- **anisotropic scale**: x, y and z scaled by separate factors, the resulting height and
  equatorial diameter kept inside the species definition's `height_range_m` and
  `diameter_range_m` (and the shape inside 0.95 of its radius bound);
- **bend**: the centre line bowed sideways, both ends staying on the +z axis
  (`fruitmap.shapes.radial_mesh.bow`, the procedural fruit's own bend);
- **lobing and taper**: the distance from the axis modulated by 1 + a cos(k theta + phi) w(z)
  (k = 3-5 lobes, fading to both poles) and by a linear taper along z;
- **SDF mixture**: (1 - t) SDF_a + t SDF_b of two training shapes on a grid, meshed by
  marching cubes (a shape between two fruits; the idea is the interpolation that DeepSDF's
  latent space is meant to learn, given to it as data).

The vertex maps are injective with a positive Jacobian (each keeps z and the angle around the
axis, and moves points along their own ray from the axis or by a shift that depends on z only),
so a watertight mesh stays watertight and embedded. Every result is checked to be closed,
consistently wound and of positive volume (not for self-intersection: that rests on the maps'
injectivity), re-centred at its bounding box (the object frame's origin) and drawn from a
seeded generator, so the same arguments give the same shapes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.shapes.radial_mesh import bow
from fruitmap.species_definition import SpeciesDefinition

# Shapes are kept inside this fraction of the radius bound (the SDF samples' sphere).
_RADIUS_MARGIN = 0.95


@dataclass(frozen=True)
class AugmentationConfig:
    """How many shapes to make and how far each deformation may go."""

    per_shape: int = 12  # new shapes per given shape (deformed or mixed)
    scale_spread: float = 0.12  # each axis' factor within 1 +- this, before the range clip
    max_bow: float = 0.08  # bow of the centre line, fraction of the half height
    max_lobe: float = 0.05  # lobing amplitude a
    max_taper: float = 0.08  # x, y scaled by 1 + c t, t = -1 bottom .. +1 top
    mix_fraction: float = 0.25  # share of the new shapes that are SDF mixtures
    mix_grid: int = 72  # SDF grid nodes per axis for a mixture (over +- the radius bound)
    seed: int = 0

    def check(self) -> None:
        problems = []
        if self.per_shape < 0:
            problems.append(f"per_shape must be >= 0, got {self.per_shape}")
        for name in ("scale_spread", "max_bow", "max_lobe", "max_taper"):
            if not 0.0 <= getattr(self, name) < 0.5:
                problems.append(f"{name} must be in [0, 0.5), got {getattr(self, name)}")
        if not 0.0 <= self.mix_fraction <= 1.0:
            problems.append(f"mix_fraction must be in [0, 1], got {self.mix_fraction}")
        if not 16 <= self.mix_grid <= 256:
            problems.append(f"mix_grid must be in [16, 256], got {self.mix_grid}")
        if problems:
            raise InvalidArgumentError("augmentation: " + "; ".join(problems), reason="BAD_ARG")

    def to_json(self) -> dict:
        return asdict(self)


def augment_shapes(
    meshes: Sequence[trimesh.Trimesh],
    definition: SpeciesDefinition,
    config: AugmentationConfig | None = None,
) -> list[trimesh.Trimesh]:
    """`config.per_shape` new shapes for each of `meshes` (the given ones are not included),
    within `definition`'s size ranges and radius bound."""
    config = config or AugmentationConfig()
    config.check()
    rng = np.random.default_rng([config.seed, len(meshes)])
    grids = _SdfGrids(definition, config.mix_grid)
    made = []
    for index, mesh in enumerate(meshes):
        for _ in range(config.per_shape):
            if len(meshes) > 1 and rng.uniform() < config.mix_fraction:
                other = int(rng.choice([i for i in range(len(meshes)) if i != index]))
                t = rng.uniform(0.25, 0.75)
                base = grids.mixture(meshes, index, other, t)
            else:
                base = mesh
            made.append(deformed(base, definition, config, rng))
    return made


def deformed(
    mesh: trimesh.Trimesh,
    definition: SpeciesDefinition,
    config: AugmentationConfig,
    rng: np.random.Generator,
) -> trimesh.Trimesh:
    """`mesh` bent, lobed, tapered and scaled by one random draw of each deformation."""
    vertices = np.array(mesh.vertices, dtype=np.float64)
    vertices = lobed_and_tapered(
        vertices,
        lobes=int(rng.integers(3, 6)),
        amplitude=rng.uniform(0.0, config.max_lobe),
        phase_rad=rng.uniform(0.0, 2.0 * np.pi),
        taper=rng.uniform(-config.max_taper, config.max_taper),
    )
    half_height = 0.5 * float(np.ptp(vertices[:, 2]))
    vertices = bow(vertices, rng.uniform(0.0, config.max_bow) * half_height, rng.uniform(0, 6.3))
    factors = 1.0 + rng.uniform(-config.scale_spread, config.scale_spread, 3)
    vertices = _scaled_into_ranges(vertices, factors, definition)
    return _finished(vertices, np.asarray(mesh.faces))


def lobed_and_tapered(
    vertices: np.ndarray, *, lobes: int, amplitude: float, phase_rad: float, taper: float
) -> np.ndarray:
    """(x, y, z) -> (x, y) s(theta, z) with s = (1 + a cos(k theta + phi) w(t)) (1 + c t), t = z
    scaled to [-1, 1] and w(t) = 1 - t^2 (no lobes at the poles). s > 0 depends on the angle
    around the axis and on z, not on the distance r, so every half-plane of constant angle is
    scaled along its rays: the map is injective and keeps orientation."""
    if not (abs(amplitude) < 1.0 and abs(taper) < 1.0):
        raise ValueError("lobe amplitude and taper must stay below 1 in magnitude")
    z = vertices[:, 2]
    t = (2.0 * z - z.min() - z.max()) / max(float(np.ptp(z)), 1e-12)
    theta = np.arctan2(vertices[:, 1], vertices[:, 0])
    scale = (1.0 + amplitude * np.cos(lobes * theta + phase_rad) * (1.0 - t**2)) * (1.0 + taper * t)
    out = vertices.copy()
    out[:, :2] *= scale[:, None]
    return out


def _scaled_into_ranges(
    vertices: np.ndarray, factors: np.ndarray, definition: SpeciesDefinition
) -> np.ndarray:
    """Scale by `factors` (x, y, z), then uniformly so that height and equatorial diameter
    lie within the definition's ranges where one uniform factor can do that, then down to the
    radius margin if needed."""
    from fruitmap.geometry.fruit_size import max_feret_diameter

    out = vertices * factors
    out -= 0.5 * (out.min(axis=0) + out.max(axis=0))
    height = float(np.ptp(out[:, 2]))
    diameter = max_feret_diameter(out[:, :2])
    # Uniform factors that put each size in its range: intersect the two intervals.
    low = max(definition.height_range_m[0] / height, definition.diameter_range_m[0] / diameter)
    high = min(definition.height_range_m[1] / height, definition.diameter_range_m[1] / diameter)
    uniform = float(np.clip(1.0, low, high)) if low <= high else float(np.sqrt(low * high))
    out *= uniform
    radius = float(np.linalg.norm(out, axis=1).max())
    limit = _RADIUS_MARGIN * definition.radius_bound_m
    return out * (limit / radius) if radius > limit else out


class _SdfGrids:
    """Each mesh's SDF on one grid over +- the radius bound, computed once, and mixtures."""

    def __init__(self, definition: SpeciesDefinition, nodes: int):
        self.definition = definition
        self.axis = np.linspace(-definition.radius_bound_m, definition.radius_bound_m, nodes)
        self.values: dict[int, np.ndarray] = {}

    def _of(self, meshes: Sequence[trimesh.Trimesh], index: int) -> np.ndarray:
        from fruitmap.priors.sdf_samples import signed_distance

        if index not in self.values:
            axis = self.axis
            grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1)
            values = signed_distance(meshes[index], grid.reshape(-1, 3))
            self.values[index] = values.reshape((len(axis),) * 3)
        return self.values[index]

    def mixture(
        self, meshes: Sequence[trimesh.Trimesh], a: int, b: int, t: float
    ) -> trimesh.Trimesh:
        """The zero level set of (1 - t) SDF_a + t SDF_b."""
        from fruitmap.priors.meshing import surface_mesh

        values = (1.0 - t) * self._of(meshes, a) + t * self._of(meshes, b)
        step = float(self.axis[1] - self.axis[0])
        mesh = surface_mesh(values, float(self.axis[0]), step, self.definition.clamp_distance_m)
        return _finished(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces))


def _finished(vertices: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    vertices = vertices - 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0):
        raise RuntimeError("an augmented shape is not a closed outward surface")
    return mesh
