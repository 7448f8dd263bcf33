"""The fruits of a synthetic row: where their true shapes come from, and how they are hung.

Shapes are procedural (`fruitmap.shapes.procedural.generate_fruit`) with seeds drawn from
`fruitmap.species.SCENE_SEEDS`, disjoint from every seed a prior was trained on, or meshes given
by the user in the object frame (centred bounding box, +z to the peduncle, metres), used as given.

Each fruit's pose is a Sim(3): T_world_object = [s R | t]. The peduncle axis (+z) is tilted
0-45 deg from the vertical; the fruit hangs below the point it grows from; it never cuts a stem
or another fruit, except that some are pushed against a neighbour until they touch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.species import SCENE_SEEDS, species_info

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off", ".glb")
# Fruits never overlap by more than this, and a touching pair ends up closer than this.
CONTACT_TOLERANCE_M = 0.0008


@dataclass
class SceneFruit:
    id: int
    species: str
    mesh_object: trimesh.Trimesh  # object frame, as generated or as given
    T_world_object: np.ndarray  # 4x4 Sim(3), rotation block = scale x R
    scale: float
    colour: np.ndarray
    source: str  # "procedural seed N" or the user mesh file
    touching: list[int] = field(default_factory=list)

    @property
    def vertices_world(self) -> np.ndarray:
        v = np.asarray(self.mesh_object.vertices)
        return v @ self.T_world_object[:3, :3].T + self.T_world_object[:3, 3]

    @property
    def top_world(self) -> np.ndarray:
        """The peduncle end: the top of the object-frame bounding box along +z, in the world."""
        top = np.array([0.0, 0.0, self.mesh_object.bounds[1, 2], 1.0])
        return (self.T_world_object @ top)[:3]

    def mesh_world(self) -> trimesh.Trimesh:
        mesh = self.mesh_object.copy()
        mesh.apply_transform(self.T_world_object)
        return mesh


class FruitShapes:
    """Yields the true object-frame shapes of the fruits of one scene, in order."""

    def __init__(
        self,
        species: str,
        rng: np.random.Generator,
        mesh_dir: str | Path | None = None,
    ):
        species_info(species)
        self.species = species
        self._rng = rng
        self._meshes: list[tuple[trimesh.Trimesh, str]] = []
        if mesh_dir is not None:
            self._meshes = load_fruit_meshes(mesh_dir)

    def next(self, index: int) -> tuple[trimesh.Trimesh, str]:
        if self._meshes:
            mesh, name = self._meshes[index % len(self._meshes)]
            return mesh.copy(), name
        from fruitmap.shapes.procedural import generate_fruit

        seed = int(self._rng.integers(SCENE_SEEDS.start, SCENE_SEEDS.stop))
        return generate_fruit(self.species, seed), f"procedural seed {seed}"


def load_fruit_meshes(mesh_dir: str | Path) -> list[tuple[trimesh.Trimesh, str]]:
    """Every mesh file in `mesh_dir` (sorted by name), checked to look like object-frame fruit."""
    mesh_dir = Path(mesh_dir)
    if not mesh_dir.is_dir():
        raise InvalidArgumentError(
            f"--fruit-meshes {mesh_dir}: not a folder", reason="BAD_MESH_DIR"
        )
    files = sorted(p for p in mesh_dir.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise InvalidArgumentError(
            f"--fruit-meshes {mesh_dir}: no mesh files ({', '.join(MESH_SUFFIXES)})",
            reason="BAD_MESH_DIR",
        )
    meshes = []
    for path in files:
        try:
            mesh = trimesh.load(path, force="mesh", process=False)
        except Exception as error:  # trimesh raises many types on bad files
            raise InvalidArgumentError(
                f"{path}: cannot read mesh ({error})", reason="BAD_MESH"
            ) from None
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise InvalidArgumentError(f"{path}: holds no triangles", reason="BAD_MESH")
        extent = float(np.max(mesh.extents))
        centre = 0.5 * mesh.bounds.sum(axis=0)
        if not 0.005 < extent < 0.5:
            raise InvalidArgumentError(
                f"{path}: largest extent {extent:.4g} is not a fruit size in metres",
                reason="BAD_MESH",
            )
        if np.linalg.norm(centre) > 0.1 * extent:
            raise InvalidArgumentError(
                f"{path}: bounding-box centre {np.round(centre, 4).tolist()} is not at the origin; "
                "meshes must be in the object frame (`fruitmap scans import` brings raw scans "
                "there)",
                reason="BAD_MESH",
            )
        meshes.append((mesh, str(path)))
    return meshes


def tilted_rotation(rng: np.random.Generator, tilt_towards_rad: float, max_tilt_deg: float = 45.0):
    """A rotation whose +z leans 0..max_tilt from the vertical, about a random spin."""
    from scipy.spatial.transform import Rotation

    tilt = np.radians(rng.uniform(0.0, max_tilt_deg))
    spin = rng.uniform(0.0, 2.0 * np.pi)
    # Lean +z towards azimuth `tilt_towards_rad`: a rotation about the horizontal axis normal to it.
    axis = np.array([-np.sin(tilt_towards_rad), np.cos(tilt_towards_rad), 0.0])
    lean = Rotation.from_rotvec(axis * tilt)
    return (lean * Rotation.from_euler("z", spin)).as_matrix()


def sim3(scale: float, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = scale * R
    T[:3, 3] = t
    return T


class Occupancy:
    """Inside tests against the fruits placed so far (ray-parity occupancy, Open3D)."""

    def __init__(self):
        self._scenes: list = []
        self._centres = np.zeros((0, 3))
        self._radii = np.zeros(0)

    def add(self, fruit: SceneFruit) -> None:
        import open3d as o3d

        vertices = fruit.vertices_world
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(vertices.astype(np.float32)),
            o3d.core.Tensor(np.asarray(fruit.mesh_object.faces, dtype=np.uint32)),
        )
        centre = fruit.T_world_object[:3, 3]
        self._scenes.append(scene)
        self._centres = np.vstack([self._centres, centre])
        self._radii = np.append(self._radii, np.linalg.norm(vertices - centre, axis=1).max())

    def overlaps(self, vertices: np.ndarray, skip: int | None = None) -> bool:
        """Whether any of `vertices` lies inside a placed fruit (except number `skip`)."""
        import open3d as o3d

        if len(self._scenes) == 0:
            return False
        # Bounding spheres first: most probes (leaves) are nowhere near most fruits.
        centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        reach = np.linalg.norm(vertices - centre, axis=1).max()
        candidates = np.flatnonzero(
            np.linalg.norm(self._centres - centre, axis=1) < self._radii + reach
        )
        for index in candidates:
            if index == skip:
                continue
            near = np.linalg.norm(vertices - self._centres[index], axis=1) < self._radii[index]
            if not near.any():
                continue
            query = o3d.core.Tensor(vertices[near].astype(np.float32))
            if self._scenes[index].compute_occupancy(query).numpy().any():
                return True
        return False


def fruit_colour(profile, rng: np.random.Generator, cultivar: np.ndarray) -> np.ndarray:
    """Albedo of one fruit: the row's ripe cultivar colour, or unripe, or a blend (breaking)."""
    unripe = np.asarray(profile.unripe_colour)
    if rng.uniform() < profile.ripe_fraction:
        ripeness = 1.0
    else:
        ripeness = rng.choice([0.0, 0.0, rng.uniform(0.3, 0.7)])
    colour = ripeness * cultivar + (1.0 - ripeness) * unripe
    return np.clip(colour * rng.normal(1.0, 0.06), 0.0, 1.0)


def size_scales(n: int, rng: np.random.Generator) -> np.ndarray:
    """Per-fruit Sim(3) scales: mostly 1 (the shape carries its own size), plus a few small
    (young, 0.55-0.7) and large (1.15-1.25) fruits, which stress tracking and the scale bound."""
    scales = np.ones(n)
    kinds = rng.choice(3, size=n, p=[0.76, 0.12, 0.12])
    if n >= 5:  # make sure both extremes occur
        first_two = rng.permutation(n)[:2]
        kinds[first_two] = [1, 2]
    scales[kinds == 1] = rng.uniform(0.55, 0.7, size=(kinds == 1).sum())
    scales[kinds == 2] = rng.uniform(1.15, 1.25, size=(kinds == 2).sum())
    return scales
