"""Procedural fruit generators: closed meshes in the object frame, realistic sizes, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from fruitmap.errors import NotFoundError
from fruitmap.priors.sdf_samples import signed_distance
from fruitmap.shapes import generate_fruit, generate_strawberry, generate_sweet_pepper
from fruitmap.shapes.sweet_pepper import sweet_pepper_params
from fruitmap.species import TRAINING_SEEDS, species_info

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric

SPECIES = ["sweet_pepper", "strawberry"]
SEEDS = [TRAINING_SEEDS.start + 37 * i for i in range(20)]


@pytest.fixture(scope="module", params=SPECIES)
def fruits(request) -> tuple[str, list[trimesh.Trimesh]]:
    return request.param, [generate_fruit(request.param, seed) for seed in SEEDS]


def test_closed_outward_and_moderate_size(fruits):
    _, meshes = fruits
    for mesh in meshes:
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0
        assert 2_000 <= len(mesh.faces) <= 10_000


def test_heights_in_species_range_and_inside_bounding_sphere(fruits):
    species, meshes = fruits
    info = species_info(species)
    heights = np.array([m.extents[2] for m in meshes])
    lo, hi = info.height_range_m
    assert np.all((heights >= lo) & (heights <= hi))
    # Sizes vary over the range, not one shape scaled to one size.
    assert np.ptp(heights) > 0.4 * (hi - lo)
    for mesh in meshes:
        assert np.linalg.norm(mesh.vertices, axis=1).max() < info.radius_bound_m


def test_bounding_box_centred_at_origin(fruits):
    _, meshes = fruits
    for mesh in meshes:
        assert np.allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-12)


def test_shapes_vary_beyond_scale(fruits):
    # Normalised by height, widths/height ratios still spread: the shape itself varies.
    _, meshes = fruits
    ratios = np.array([m.extents[:2].mean() / m.extents[2] for m in meshes])
    assert np.ptp(ratios) > 0.2


@pytest.mark.parametrize("generate", [generate_sweet_pepper, generate_strawberry])
def test_deterministic_per_seed(generate):
    first, again, other = generate(11), generate(11), generate(12)
    assert np.array_equal(first.vertices, again.vertices)
    assert np.array_equal(first.faces, again.faces)
    assert not np.allclose(first.vertices, other.vertices)


def _axis_surface_top(mesh: trimesh.Trimesh) -> float:
    """z where the +z axis leaves the fruit: a ray straight down the axis from above."""
    z = np.linspace(mesh.bounds[1, 2], 0.0, 2000)
    points = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1)
    inside = signed_distance(mesh, points) < 0.0
    return float(z[np.argmax(inside)])


def test_pepper_stem_cavity_is_at_plus_z():
    # On the axis the top surface lies below the shoulders: the stem cavity dimple at +z.
    for seed in SEEDS[:8]:
        mesh = generate_sweet_pepper(seed)
        depth = mesh.bounds[1, 2] - _axis_surface_top(mesh)
        assert depth > 0.03 * mesh.extents[2], seed


def _slice_area(mesh: trimesh.Trimesh, z: float) -> float:
    section = mesh.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0])
    # Shoelace formula over each closed loop of the cut (star-shaped fruit: one loop).
    area = 0.0
    for loop in section.discrete:
        x, y = loop[:, 0], loop[:, 1]
        area += 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return area


def test_wide_end_at_plus_z():
    # Both species are widest at the peduncle / calyx end: slices at +25 % of the height are
    # larger than at -25 %, and strawberries narrow strongly to the tip.
    for species in SPECIES:
        for seed in SEEDS[:8]:
            mesh = generate_fruit(species, seed)
            h = mesh.extents[2]
            upper, lower = _slice_area(mesh, 0.25 * h), _slice_area(mesh, -0.25 * h)
            assert upper > lower, (species, seed)
            if species == "strawberry":
                assert _slice_area(mesh, -0.4 * h) < 0.6 * upper, seed


def _lobe_count(mesh: trimesh.Trimesh) -> int:
    """Local maxima of the radius around the axis, below the middle (towards the blossom end)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh.faces.astype(np.uint32)),
    )
    # Rays from a point on the axis outwards, every 2 degrees: the radius profile of the slice.
    angles = np.linspace(0.0, 2.0 * np.pi, 180, endpoint=False)
    rays = np.zeros((180, 6), dtype=np.float32)
    rays[:, 2] = -0.15 * mesh.extents[2]
    rays[:, 3], rays[:, 4] = np.cos(angles), np.sin(angles)
    profile = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    # Circular smoothing over 10 degrees removes facet noise; then count circular peaks.
    profile = np.convolve(np.concatenate([profile[-2:], profile, profile[:2]]), np.ones(5), "valid")
    left, right = np.roll(profile, 1), np.roll(profile, -1)
    return int(((profile > left) & (profile >= right)).sum())


def test_pepper_lobe_count_matches_params():
    # One slice cannot always tell a narrow lobe or a shallow crease (16 of these 20 match).
    counts = []
    for seed in SEEDS:
        n_lobes = sweet_pepper_params(seed).n_lobes
        assert n_lobes in (3, 4)
        counts.append((_lobe_count(generate_sweet_pepper(seed)), n_lobes))
    matched = sum(found == wanted for found, wanted in counts)
    assert matched >= 0.75 * len(counts), counts
    assert {wanted for _, wanted in counts} == {3, 4}


def test_unknown_species_is_not_found():
    with pytest.raises(NotFoundError) as error:
        generate_fruit("banana", 0)
    assert error.value.reason == "UNKNOWN_SPECIES"


# The variety of real fruit (second random stream): each feature at its largest, and all at once,
# against the same fruit without any of it.
def _smallest_lobe(p):
    spacing = 2.0 * np.pi / p.n_lobes
    angles = np.array(p.lobe_angles_rad)
    angles[-1] += 0.2 * spacing
    angles[1] -= 0.2 * spacing
    sizes = (0.88 * 0.92, *p.lobe_sizes[1:])
    return {"small_lobe": 0, "lobe_angles_rad": tuple(angles), "lobe_sizes": sizes}


PEPPER_NONE = {
    "small_lobe": -1,
    "shoulder_tilt": 0.0,
    "cavity_offset_rad": 0.0,
    "blossom_point": 0.0,
}
PEPPER_EXTREMES = {
    "small lobe": _smallest_lobe,
    "tilted shoulders": lambda p: {"shoulder_tilt": 0.2},
    "stem off the axis": lambda p: {"cavity_offset_rad": 0.12},
    "pointed blossom end": lambda p: {"blossom_point": 0.3},
}
STRAWBERRY_NONE = {"neck_depth": 0.0, "shoulder_tilt": 0.0}
STRAWBERRY_EXTREMES = {
    "long conic": lambda p: {"aspect": 1.2 * 1.3},
    "wedged": lambda p: {"flatness": 0.75 * 0.8},
    "neck": lambda p: {"neck_depth": 0.12},
    "tilted shoulders": lambda p: {"shoulder_tilt": 0.15},
}


def _extreme_meshes(species: str):
    """(label, seed, mesh, the mesh without the variety) for every extreme, and all together."""
    from fruitmap.shapes.strawberry import strawberry_from_params, strawberry_params
    from fruitmap.shapes.sweet_pepper import sweet_pepper_from_params

    if species == "sweet_pepper":
        params_of, build = sweet_pepper_params, sweet_pepper_from_params
        none, extremes = PEPPER_NONE, PEPPER_EXTREMES
    else:
        params_of, build = strawberry_params, strawberry_from_params
        none, extremes = STRAWBERRY_NONE, STRAWBERRY_EXTREMES
    for seed in SEEDS[:4]:
        base = dataclasses.replace(params_of(seed), **none)
        unchanged = build(base)
        combined = {k: v for change in extremes.values() for k, v in change(base).items()}
        for label, change in [*((k, f(base)) for k, f in extremes.items()), ("all", combined)]:
            yield label, seed, build(dataclasses.replace(base, **change)), unchanged


@pytest.mark.parametrize("species", SPECIES)
def test_variety_at_its_extremes_stays_closed_and_in_the_object_frame(species):
    info = species_info(species)
    for label, seed, mesh, unchanged in _extreme_meshes(species):
        where = (species, label, seed)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0, where
        assert np.allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-12), where
        assert np.isclose(mesh.extents[2], unchanged.extents[2]), where
        assert np.linalg.norm(mesh.vertices, axis=1).max() < info.radius_bound_m, where
        # Each change does change the shape.
        assert np.abs(mesh.vertices - unchanged.vertices).max() > 1e-3 * mesh.extents[2], where
        # The wide end stays at +z.
        h = mesh.extents[2]
        assert _slice_area(mesh, 0.25 * h) > _slice_area(mesh, -0.25 * h), where


def test_variety_is_drawn_for_a_share_of_the_fruits():
    from fruitmap.shapes.strawberry import strawberry_params

    seeds = range(TRAINING_SEEDS.start, TRAINING_SEEDS.start + 200)
    peppers = [sweet_pepper_params(s) for s in seeds]
    berries = [strawberry_params(s) for s in seeds]
    shares = {
        "small lobe": np.mean([p.small_lobe >= 0 for p in peppers]),
        "pointed": np.mean([p.blossom_point > 0.0 for p in peppers]),
        "pepper tilt": np.mean([p.shoulder_tilt > 0.05 for p in peppers]),
        "stem off the axis": np.mean([p.cavity_offset_rad > 0.03 for p in peppers]),
        "neck": np.mean([b.neck_depth > 0.0 for b in berries]),
        "long conic": np.mean([b.aspect > 1.2 for b in berries]),
        "strawberry tilt": np.mean([b.shoulder_tilt > 0.04 for b in berries]),
    }
    for name, share in shares.items():
        assert 0.1 < share < 0.9, (name, share)
