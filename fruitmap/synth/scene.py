"""Scene layout: a greenhouse row with plants, hanging fruits and the background, as coloured
triangle geometries for the ray caster plus the fruits' exact ground truth.

Order matters: plants' stems first, then fruits (hung from nodes or the gutter edge, kept clear of
stems and each other, some pushed together until they touch), then the leaves, turned away from
the fruits so they occlude them without cutting through them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from fruitmap.errors import InvalidArgumentError
from fruitmap.synth import background, plants
from fruitmap.synth.fruits import (
    CONTACT_TOLERANCE_M,
    FruitShapes,
    Occupancy,
    SceneFruit,
    fruit_colour,
    sim3,
    size_scales,
    tilted_rotation,
)
from fruitmap.synth.primitives import Part, Texture, concat, tube
from fruitmap.synth.profiles import RowProfile

PLACEMENT_TRIES = 60
TOUCHING_FRACTION = 0.25
SECOND_LEAF_PROBABILITY = 0.5


class Kind(IntEnum):
    """What a geometry is; the renderer shades and the segmenter reasons by kind."""

    GROUND = 1
    STRUCTURE = 2
    WALL = 3
    STEM = 4
    LEAF = 5
    PEDICEL = 6
    FRUIT = 7


@dataclass
class Geometry:
    kind: Kind
    part: Part
    fruit_id: int = 0
    texture: Texture | None = None  # overrides the face colours where given


@dataclass
class Scene:
    profile: RowProfile
    geometries: list[Geometry]
    fruits: list[SceneFruit]


def _segment_distances(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance of each point to a polyline."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.einsum("psk,sk->ps", points[:, None, :] - a[None], ab) / np.einsum("sk,sk->s", ab, ab)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=2).min(axis=1)


class _Layout:
    """Mutable state while one scene is laid out."""

    def __init__(self, profile: RowProfile, rng: np.random.Generator, shapes: FruitShapes):
        self.profile, self.rng, self.shapes = profile, rng, shapes
        self.stems: list[np.ndarray] = []
        self.fruits: list[SceneFruit] = []
        self.occupancy = Occupancy()
        self.pedicels: list[Part] = []
        self.fruit_nodes: list[tuple[plants.Node, float]] = []  # (node, azimuth of the fruit)
        self.cultivar = np.asarray(profile.ripe_colours[rng.integers(len(profile.ripe_colours))])

    def clear_of_stems(self, vertices: np.ndarray, margin_m: float) -> bool:
        centre = vertices.mean(axis=0)
        reach = np.linalg.norm(vertices - centre, axis=1).max() + 0.05
        for stem in self.stems:
            if np.abs(stem[:, :2] - centre[:2]).min(axis=0).max() > reach:
                continue
            if _segment_distances(vertices, stem).min() < self.profile.stem_radius_m + margin_m:
                return False
        return True

    def fits(self, fruit: SceneFruit) -> bool:
        vertices = fruit.vertices_world
        return self.clear_of_stems(vertices, 0.002) and not self.occupancy.overlaps(vertices)

    def hang(self, mesh, source, fruit_id, scale, R, anchor, outward, centre_z) -> SceneFruit:
        """Fruit placed so its body clears `anchor` horizontally along `outward`."""
        v = np.asarray(mesh.vertices) @ (scale * R).T
        back = float(np.max(-(v[:, :2] @ outward[:2])))
        centre = anchor + outward * (back + self.profile.stem_radius_m + 0.004)
        centre[2] = centre_z
        colour = fruit_colour(self.profile, self.rng, self.cultivar)
        return SceneFruit(
            fruit_id, self.profile.species, mesh, sim3(scale, R, centre), scale, colour, source
        )

    def touch(self, fruit: SceneFruit, neighbour: SceneFruit) -> SceneFruit | None:
        """Move `fruit` beside `neighbour` along a random horizontal direction until they touch."""
        import open3d as o3d

        u = plants.direction(self.rng.uniform(0.0, 2.0 * np.pi), 0.0)
        centre_a = neighbour.T_world_object[:3, 3]
        local = fruit.vertices_world - fruit.T_world_object[:3, 3]
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(local.astype(np.float32)),
            o3d.core.Tensor(np.asarray(fruit.mesh_object.faces, dtype=np.uint32)),
        )
        a_vertices = neighbour.vertices_world
        dz = self.rng.uniform(-0.3, 0.3) * np.ptp(local[:, 2])
        single = Occupancy()
        single.add(neighbour)

        def overlap(t: float) -> bool:
            centre = centre_a + u * t + np.array([0.0, 0.0, dz])
            inside_b = scene.compute_occupancy(
                o3d.core.Tensor((a_vertices - centre).astype(np.float32))
            )
            return bool(inside_b.numpy().any()) or single.overlaps(local + centre)

        lo = 0.0
        hi = float(
            np.linalg.norm(local, axis=1).max()
            + np.linalg.norm(a_vertices - centre_a, axis=1).max()
        )
        if overlap(hi):
            return None
        while hi - lo > CONTACT_TOLERANCE_M / 2:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if overlap(mid) else (lo, mid)
        T = fruit.T_world_object.copy()
        T[:3, 3] = centre_a + u * hi + np.array([0.0, 0.0, dz])
        placed = SceneFruit(
            fruit.id, fruit.species, fruit.mesh_object, T, fruit.scale, fruit.colour, fruit.source
        )
        placed.touching.append(neighbour.id)
        return placed

    def add_fruit(self, fruit: SceneFruit, pedicel: Part) -> None:
        for other in self.fruits:
            if other.id in fruit.touching:
                other.touching.append(fruit.id)
        self.fruits.append(fruit)
        self.occupancy.add(fruit)
        self.pedicels.append(pedicel)

    def blocked(self, points: np.ndarray) -> bool:
        return self.occupancy.overlaps(points)


def _pedicel(points: list[np.ndarray], radius: float, colour) -> Part:
    return tube(np.stack(points), radius, colour, sides=6)


def _place_pepper_fruits(layout: _Layout, nodes, n_fruits: int, x_range) -> None:
    profile, rng = layout.profile, layout.rng
    lo, hi = profile.fruit_band_m
    candidates = [
        n
        for n in nodes
        if x_range[0] <= n.position[0] <= x_range[1] and lo + 0.03 < n.position[2] < hi + 0.1
    ]
    if not candidates:
        raise InvalidArgumentError(
            "the row is too short to hang any fruit", reason="SCENE_TOO_SMALL"
        )
    scales = size_scales(n_fruits, rng)
    for index in range(n_fruits):
        mesh, source = layout.shapes.next(index)
        placed = None
        for attempt in range(PLACEMENT_TRIES):
            node = candidates[rng.integers(len(candidates))]
            # Mostly towards the aisle (-y), sometimes sideways or behind the stem.
            azimuth = -np.pi / 2 + rng.normal(0.0, 0.9)
            outward = plants.direction(azimuth, 0.0)
            R = tilted_rotation(rng, azimuth + np.pi)  # peduncle leans back towards the stem
            top = float(np.max((np.asarray(mesh.vertices) @ (scales[index] * R).T)[:, 2]))
            centre_z = node.position[2] - rng.uniform(*profile.pedicel_length_m) * 0.6 - top
            fruit = layout.hang(
                mesh, source, index + 1, scales[index], R, node.position, outward, centre_z
            )
            if (
                layout.fruits
                and rng.uniform() < TOUCHING_FRACTION
                and attempt < PLACEMENT_TRIES // 2
            ):
                neighbour_index = int(rng.integers(len(layout.fruits)))
                fruit = layout.touch(fruit, layout.fruits[neighbour_index])
                if fruit is None:
                    continue
                # Both grow from one node: peppers often set two fruits at a node.
                node, azimuth = layout.fruit_nodes[neighbour_index]
            if layout.fits(fruit):
                placed = (fruit, node)
                layout.fruit_nodes.append((node, azimuth))
                break
        if placed is None:
            raise InvalidArgumentError(
                f"could not fit {n_fruits} fruits without overlap; use fewer fruits or more frames",
                reason="SCENE_TOO_SMALL",
            )
        fruit, node = placed
        top = fruit.top_world
        elbow = 0.5 * (node.position + top) + np.array([0.0, 0.0, 0.01])
        pedicel = _pedicel([node.position, elbow, top], profile.pedicel_radius_m,
                           plants.vary(profile.stem_colour, rng, 0.06))  # fmt: skip
        layout.add_fruit(fruit, pedicel)


def _calyx(fruit: SceneFruit, rng: np.random.Generator) -> Part:
    """Strawberry sepals: small blades radiating from the fruit top, raised a little."""
    R = fruit.T_world_object[:3, :3] / fruit.scale
    z_axis = R[:, 2]
    width = float(np.ptp(fruit.mesh_object.vertices[:, 0])) * fruit.scale
    base = fruit.top_world + z_axis * 0.0015
    sepals = []
    count = int(rng.integers(8, 11))
    for k in range(count):
        angle = 2 * np.pi * k / count + rng.normal(0, 0.1)
        radial = R[:, 0] * np.cos(angle) + R[:, 1] * np.sin(angle)
        axis = radial * np.cos(0.35) + z_axis * np.sin(0.35)
        sepals.append(
            plants.leaf_blade(base, axis, width * rng.uniform(0.35, 0.5), width * 0.14,
                              np.array([0.12, 0.32, 0.08]), rng, droop=-0.2, fold=0.1)
        )  # fmt: skip
    return concat(sepals)


def _place_strawberry_fruits(layout: _Layout, crowns: np.ndarray, n_fruits: int, x_range) -> None:
    profile, rng = layout.profile, layout.rng
    edge_y = -profile.gutter_half_width_m
    scales = size_scales(n_fruits, rng)
    outward = np.array([0.0, -1.0, 0.0])
    for index in range(n_fruits):
        mesh, source = layout.shapes.next(index)
        placed = None
        for attempt in range(PLACEMENT_TRIES):
            x = rng.uniform(*x_range)
            anchor = np.array([x, edge_y - rng.uniform(0.0, 0.03), profile.gutter_top_m])
            R = tilted_rotation(rng, rng.uniform(0.0, 2.0 * np.pi))
            fruit = layout.hang(mesh, source, index + 1, scales[index], R, anchor, outward,
                                rng.uniform(*profile.fruit_band_m))  # fmt: skip
            if (
                layout.fruits
                and rng.uniform() < 2 * TOUCHING_FRACTION
                and attempt < PLACEMENT_TRIES // 2
            ):
                fruit = layout.touch(fruit, layout.fruits[rng.integers(len(layout.fruits))])
                if fruit is None:
                    continue
            if fruit.vertices_world[:, 1].max() > edge_y - 0.002:
                continue  # would cut into the gutter
            if layout.fits(fruit):
                placed = fruit
                break
        if placed is None:
            raise InvalidArgumentError(
                f"could not fit {n_fruits} fruits without overlap; use fewer fruits or more frames",
                reason="SCENE_TOO_SMALL",
            )
        crown = crowns[np.argmin(np.abs(crowns[:, 0] - placed.T_world_object[0, 3]))]
        top = placed.top_world
        rim = np.array([top[0], edge_y + 0.01, profile.gutter_top_m + 0.015])
        over = np.array([top[0], edge_y - 0.01, profile.gutter_top_m])
        # The hanging part sags and swings a little; it is not a plumb line.
        sag = 0.5 * (over + top) + np.array([rng.normal(0, 0.015), -rng.uniform(0.0, 0.02), 0.0])
        points = [crown, rim, over, sag, top + np.array([0, 0, 0.004])]
        truss = _pedicel(
            points, profile.pedicel_radius_m, plants.vary(profile.stem_colour, rng, 0.06)
        )
        layout.add_fruit(placed, concat([truss, _calyx(placed, rng)]))


def build_scene(
    profile: RowProfile,
    n_fruits: int,
    view_x_range: tuple[float, float],
    rng: np.random.Generator,
    shapes: FruitShapes,
) -> Scene:
    """Lay out a row whose fruits hang within `view_x_range` (what the camera passes)."""
    x0, x1 = view_x_range[0] - 2.0, view_x_range[1] + 2.0  # ground, gutters and wall
    layout = _Layout(profile, rng, shapes)
    leaves: list[Part] = []
    wall_y = profile.next_row_y_m + 0.9
    ground, ground_texture = background.ground((x0, x1), (-1.5, wall_y), int(rng.integers(1 << 30)))
    wall, wall_texture = background.back_wall((x0, x1), wall_y, 4.0, int(rng.integers(1 << 30)))
    structure = [
        background.gutter((x0, x1), 0.0, profile),
        background.gutter((x0, x1), profile.next_row_y_m, profile),
    ]
    if profile.species == "sweet_pepper":
        structure.append(background.heating_pipes((x0, x1), 0.0))
    background_parts = [
        Geometry(Kind.GROUND, ground, texture=ground_texture),
        Geometry(Kind.STRUCTURE, concat(structure)),
        Geometry(Kind.WALL, wall, texture=wall_texture),
    ]
    stems: list[Part] = []
    rows = [
        (0.0, True, 0.8, profile.leaf_band_m[1]),
        (profile.next_row_y_m, False, 1.4, profile.next_row_leaf_top_m),
    ]
    for row_y, with_fruit, margin, leaf_top in rows:
        start, stop = view_x_range[0] - margin, view_x_range[1] + margin
        xs = np.arange(start, stop, profile.plant_spacing_m) + rng.uniform(-0.04, 0.04)
        blocked = layout.blocked if with_fruit else plants.never_blocked
        if profile.species == "sweet_pepper":
            offset = np.array([0.0, row_y, 0.0])
            row_stems = [s + offset for x in xs for s in plants.pepper_stems(x, profile, rng)]
            nodes = plants.stem_nodes(row_stems, profile, rng, leaf_top)
            if with_fruit:
                layout.stems = row_stems
                _place_pepper_fruits(layout, nodes, n_fruits, view_x_range)
            fruit_azimuths = {id(node): azimuth for node, azimuth in layout.fruit_nodes}
            for node in nodes:
                # A leaf at a fruit's node grows out over it, as on the plant; a side shoot
                # sometimes adds a smaller second leaf.
                azimuth = fruit_azimuths.get(id(node))
                leaves.append(plants.pepper_leaf(node, profile, rng, blocked, azimuth))
                if rng.uniform() < SECOND_LEAF_PROBABILITY:
                    leaves.append(plants.pepper_leaf(node, profile, rng, blocked, size=0.75))
            stems += [
                tube(s, profile.stem_radius_m, plants.vary(profile.stem_colour, rng, 0.05))
                for s in row_stems
            ]
        else:
            crowns = np.stack(
                [
                    xs,
                    row_y + rng.normal(0.0, 0.015, len(xs)),
                    np.full(len(xs), profile.gutter_top_m + 0.01),
                ],
                axis=1,
            )
            if with_fruit:
                _place_strawberry_fruits(layout, crowns, n_fruits, view_x_range)
            for crown in crowns:
                crown_axis = crown + np.array([[0.0, 0.0, -0.01], [0.0, 0.0, 0.025]])
                stems.append(tube(crown_axis, 0.012, (0.30, 0.32, 0.15)))
                n_leaves = int(rng.integers(10, 15))
                leaves += [
                    plants.strawberry_leaf(crown, profile, rng, blocked) for _ in range(n_leaves)
                ]
    geometries = [
        *background_parts,
        Geometry(Kind.STEM, concat(stems)),
        Geometry(Kind.LEAF, concat(leaves)),
        Geometry(Kind.PEDICEL, concat(layout.pedicels)),
    ]
    for fruit in layout.fruits:
        faces = np.asarray(fruit.mesh_object.faces, dtype=np.int64)
        colours = np.tile(fruit.colour.astype(np.float32), (len(faces), 1))
        colours *= rng.normal(1.0, 0.025, size=(len(faces), 1)).astype(np.float32)
        if profile.species == "strawberry":
            # Achenes: small yellowish seeds dotted over the skin.
            seeds = rng.uniform(size=len(faces)) < 0.07
            colours[seeds] = np.array([0.75, 0.62, 0.25], dtype=np.float32)
        part = Part(fruit.vertices_world, faces, np.clip(colours, 0, 1))
        geometries.append(Geometry(Kind.FRUIT, part, fruit.id))
    return Scene(profile, geometries, layout.fruits)
