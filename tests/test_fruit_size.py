"""Fruit size (fruitmap.geometry.fruit_size, completer/size_spread.py) against analytic shapes,
under any Sim(3) pose, with and without density, on an open mesh, and in a real completion."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from completer_fixtures import sphere_input, train_tiny_prior

from fruitmap.completer import plausibility
from fruitmap.completer.residual_block import FitState
from fruitmap.completer.size_spread import COST_TOLERANCE, RestartFits, diameter_range
from fruitmap.geometry import sim3, so3
from fruitmap.geometry.fruit_size import (
    DiameterRange,
    FruitSize,
    fruit_size,
    max_feret_diameter,
)
from fruitmap.priors.meshing import surface_mesh
from fruitmap.priors.prior import definition_of
from fruitmap.rpc.fruit_size_codec import size_from_proto, size_to_proto

RESOLUTION_M = 0.001


def ellipsoid_mesh(a: float, b: float, c: float):
    """Marching cubes (the completer's own) of an ellipsoid with semi-axes a, b, c along x, y, z,
    object frame, metres."""
    radius = 1.1 * max(a, b, c)
    axis = np.arange(-radius, radius + RESOLUTION_M, RESOLUTION_M)
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    # Zero exactly on the ellipsoid, negative inside: all marching cubes needs.
    sdf = (np.sqrt((x / a) ** 2 + (y / b) ** 2 + (z / c) ** 2) - 1.0) * min(a, b, c)
    return surface_mesh(sdf, axis[0], RESOLUTION_M, clamp_m=0.01)


def test_a_sphere_is_2r_tall_and_wide_with_its_volume():
    r = 0.03
    mesh = ellipsoid_mesh(r, r, r)
    size = fruit_size(mesh.vertices, mesh.faces, np.eye(4))
    # Marching cubes puts vertices on grid edges: within a fraction of the 1 mm step.
    assert size.height_m == pytest.approx(2 * r, abs=0.5 * RESOLUTION_M)
    assert size.equatorial_diameter_m == pytest.approx(2 * r, abs=0.5 * RESOLUTION_M)
    assert size.volume_watertight
    assert size.volume_m3 == pytest.approx(4 / 3 * np.pi * r**3, rel=0.01)
    assert size.mass_kg is None and size.diameter_range is None


def test_an_ellipsoid_is_2c_tall_and_2_max_ab_wide():
    a, b, c = 0.02, 0.035, 0.045
    mesh = ellipsoid_mesh(a, b, c)
    size = fruit_size(mesh.vertices, mesh.faces, np.eye(4))
    assert size.height_m == pytest.approx(2 * c, abs=0.5 * RESOLUTION_M)
    assert size.equatorial_diameter_m == pytest.approx(2 * max(a, b), abs=0.5 * RESOLUTION_M)
    assert size.volume_m3 == pytest.approx(4 / 3 * np.pi * a * b * c, rel=0.01)


def test_sizes_are_world_metres_under_any_sim3_pose():
    a, b, c = 0.02, 0.03, 0.04
    mesh = ellipsoid_mesh(a, b, c)
    upright = fruit_size(mesh.vertices, mesh.faces, np.eye(4))
    scale = 1.3
    T_world_object = sim3.from_parts(scale, so3.exp([0.4, -0.9, 2.0]), [1.5, -0.2, 0.8])
    vertices_world = sim3.act(T_world_object, mesh.vertices).astype(np.float32)
    posed = fruit_size(vertices_world, mesh.faces, T_world_object, density_kg_m3=950.0)
    assert posed.height_m == pytest.approx(scale * upright.height_m, rel=1e-5)
    assert posed.equatorial_diameter_m == pytest.approx(
        scale * upright.equatorial_diameter_m, rel=1e-5
    )
    assert posed.volume_m3 == pytest.approx(scale**3 * upright.volume_m3, rel=1e-4)
    assert posed.volume_watertight
    # Mass from the density, in kg.
    assert posed.mass_kg == pytest.approx(950.0 * posed.volume_m3, rel=1e-12)


def test_the_equatorial_diameter_is_the_widest_caliper_reading_across_the_axis():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float)
    assert max_feret_diameter(square) == pytest.approx(np.sqrt(2.0))
    line = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])  # no 2D hull: still its length
    assert max_feret_diameter(line) == pytest.approx(2 * np.sqrt(2.0))
    assert max_feret_diameter(np.zeros((1, 2))) == 0.0
    # A cone lying along x tilted about the axis: the projection's widest pair, not a slice's.
    tilted_cone = np.array([[0, 0, 0], [0.1, 0, 0.05], [0, 0.02, 0.05], [0, -0.02, 0.05]])
    size = fruit_size(tilted_cone, np.zeros((0, 3), dtype=int), np.eye(4))
    assert size.equatorial_diameter_m == pytest.approx(np.hypot(0.1, 0.02))


def test_an_open_mesh_gets_its_convex_hull_volume_and_says_so():
    r = 0.02
    mesh = ellipsoid_mesh(r, r, r)
    opened = mesh.faces[mesh.triangles_center[:, 2] < 0.9 * r]  # the top cap cut off
    size = fruit_size(mesh.vertices, opened, np.eye(4), density_kg_m3=1000.0)
    assert not size.volume_watertight
    # The hull of the remaining vertices: below the whole sphere's, above the cut sphere's.
    assert 0.98 * 4 / 3 * np.pi * r**3 < size.volume_m3 <= 4 / 3 * np.pi * r**3
    assert size.mass_kg == pytest.approx(1000.0 * size.volume_m3)
    assert size.height_m == pytest.approx(2 * r, abs=0.5 * RESOLUTION_M)  # vertices still there


def test_json_and_proto_round_trips_keep_every_field():
    full = FruitSize(0.05, 0.04, 3e-5, True, 0.03, DiameterRange(0.038, 0.042, 3))
    bare = FruitSize(0.05, 0.04, 3e-5, False)
    for size in (full, bare):
        assert FruitSize.from_json(size.to_json()) == size
        assert size_from_proto(size_to_proto(size)) == size
    assert bare.to_json()["mass_kg"] is None and bare.to_json()["diameter_range_m"] is None
    assert not size_to_proto(bare).HasField("mass_kg")
    assert not size_to_proto(bare).HasField("diameter_range_m")


# ---------------------------------------------------------------- the diameter range


BOUNDS = plausibility.PlausibilityBounds(scale_range=(0.5, 1.5), max_tilt_deg=60.0)
UPRIGHT = sim3.from_parts(1.0, np.eye(3), [0.0, 0.0, 1.0])
LYING = sim3.from_parts(1.0, so3.exp([np.radians(80.0), 0.0, 0.0]), [0.0, 0.0, 1.0])


def _fit(T_world_object, cost, diameter_m):
    state = FitState(sim3.inverse(T_world_object), np.array([diameter_m]))
    return SimpleNamespace(state=state, cost=cost)


def _coarse(state) -> float:
    return float(state.latent[0]) - 0.001  # the coarse grid reads 1 mm small


def test_the_range_spans_the_plausible_fits_within_the_cost_tolerance():
    near = 1.0 + 0.5 * COST_TOLERANCE
    fits = [
        _fit(UPRIGHT, near, 0.030),  # first fit, measured on its full mesh
        _fit(UPRIGHT, 1.0, 0.032),  # kept
        _fit(UPRIGHT, near, 0.036),  # coarse: 35 mm + the kept fit's 1 mm bias
        _fit(UPRIGHT, 1.0 + 2 * COST_TOLERANCE, 0.050),  # too costly
        _fit(LYING, 0.5, 0.020),  # cheaper but implausible
    ]
    spread = diameter_range(RestartFits(fits, 1, {0: 0.030, 1: 0.032}), BOUNDS, _coarse)
    assert spread.fits == 3
    assert spread.min_m == pytest.approx(0.030)
    assert spread.max_m == pytest.approx(0.036)


def test_no_restarts_no_range():
    assert diameter_range(None, BOUNDS, _coarse) is None
    alone = RestartFits([_fit(UPRIGHT, 1.0, 0.03)], 0, {0: 0.03})
    assert diameter_range(alone, BOUNDS, _coarse) is None
    # Restarts none of which explains the data as well: a range of one fit, said so.
    ruled_out = RestartFits([_fit(UPRIGHT, 1.0, 0.03), _fit(UPRIGHT, 9.0, 0.05)], 0, {0: 0.03})
    assert diameter_range(ruled_out, BOUNDS, _coarse) == DiameterRange(0.03, 0.03, 1)


# ---------------------------------------------------------------- in a completion


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    return train_tiny_prior(tmp_path_factory.mktemp("prior") / "strawberry.pt")


@pytest.mark.numeric
def test_a_completion_reports_the_size_of_its_mesh(prior):
    from fruitmap.completer.pipeline import complete

    result = complete(sphere_input(restart_below_coverage=0.0, spread_below_coverage=0.0), prior)
    size = result.size
    assert size == fruit_size(result.vertices_world, result.faces, result.T_world_object)
    assert 0.005 < size.equatorial_diameter_m < 0.1 and 0.005 < size.height_m < 0.1
    assert size.volume_watertight and size.volume_m3 > 0
    density = getattr(definition_of(prior), "density_kg_m3", None)
    assert size.mass_kg == (None if density is None else pytest.approx(density * size.volume_m3))
    assert size.diameter_range is None  # one fit: nothing to say
    assert result.timings["size_s"] < result.timings["total_s"]


@pytest.mark.numeric
def test_a_restarted_completion_reports_its_diameter_range(prior):
    from fruitmap.completer.pipeline import complete

    result = complete(sphere_input(restart_below_coverage=1.0, restart_rotations=3), prior)
    assert "rotations, kept" in result.status_message
    spread = result.size.diameter_range
    assert spread is not None and 1 <= spread.fits <= 4
    assert spread.min_m <= result.size.equatorial_diameter_m <= spread.max_m


@pytest.mark.numeric
def test_the_mass_uses_the_species_density_where_the_definition_has_one(prior):
    import dataclasses

    from fruitmap.completer.pipeline import complete
    from fruitmap.priors.prior import definition_of

    definition = definition_of(prior).model_copy(update={"density_kg_m3": 900.0})
    dense = dataclasses.replace(prior, definition=definition)
    result = complete(sphere_input(restart_below_coverage=0.0), dense)
    assert result.size.mass_kg == pytest.approx(900.0 * result.size.volume_m3)


def test_a_checkpoint_keeps_the_size_and_an_older_one_is_measured_again():
    import json

    from fruitmap.completer.types import CompletionResult, CompletionStatus
    from fruitmap.mapper.persistence import _result_from, _result_meta

    mesh = ellipsoid_mesh(0.02, 0.02, 0.03)
    vertices, faces = mesh.vertices.astype(np.float32), np.asarray(mesh.faces, dtype=np.int32)
    size = FruitSize(0.06, 0.04, 5e-5, True, 0.05, DiameterRange(0.039, 0.041, 2))
    result = CompletionResult(
        "strawberry", np.eye(4), 1.0, np.zeros(4), vertices, faces, CompletionStatus.CONVERGED,
        "", 3, True, {}, [], {}, size=size,
    )  # fmt: skip
    meta = json.loads(json.dumps(_result_meta(result)))
    assert _result_from(meta, vertices, faces).size == size
    del meta["size"]  # a checkpoint written before sizes existed
    assert _result_from(meta, vertices, faces).size == fruit_size(vertices, faces, np.eye(4))


def test_closedness_and_volume_agree_with_trimesh_on_closed_open_and_nonmanifold_meshes():
    import trimesh

    from fruitmap.geometry.fruit_size import is_closed, signed_volume

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    box = trimesh.creation.box((0.03, 0.04, 0.05))
    meshes = [sphere, box, trimesh.creation.capsule(0.05, 0.02)]
    meshes.append(trimesh.Trimesh(sphere.vertices, sphere.faces[1:], process=False))  # a hole
    meshes.append(  # one face twice: its edges belong to three or four faces
        trimesh.Trimesh(sphere.vertices, np.vstack([sphere.faces, sphere.faces[:1]]), process=False)
    )
    for mesh in meshes:
        mesh.apply_translation([0.7, -0.3, 1.1])  # far from the origin, as world meshes are
        assert is_closed(mesh.faces) == mesh.is_watertight
        if mesh.is_watertight:
            assert signed_volume(mesh.vertices, mesh.faces) == pytest.approx(mesh.volume, rel=1e-9)
    flipped = np.asarray(box.faces)[:, ::-1]
    assert signed_volume(box.vertices, flipped) == pytest.approx(-0.03 * 0.04 * 0.05, rel=1e-9)
    assert not is_closed(np.zeros((0, 3), dtype=int))
