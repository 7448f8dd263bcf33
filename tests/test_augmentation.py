"""Augmented training shapes: closed, in the object frame, inside the species' ranges, seeded."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from fruitmap.errors import InvalidArgumentError
from fruitmap.geometry.fruit_size import fruit_size
from fruitmap.priors.augmentation import (
    AugmentationConfig,
    augment_shapes,
    lobed_and_tapered,
)
from fruitmap.species_definition import SpeciesDefinition

DEFINITION = SpeciesDefinition(
    name="plum",
    radius_bound_m=0.04,
    clamp_distance_m=0.05,
    mesh_resolution_m=0.002,
    height_range_m=(0.025, 0.05),
    diameter_range_m=(0.025, 0.05),
)


def _ellipsoid(semi_axes) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.apply_scale(semi_axes)
    return mesh


SCANS = [_ellipsoid((0.018, 0.017, 0.02)), _ellipsoid((0.015, 0.016, 0.014))]


def _size(mesh):
    return fruit_size(mesh.vertices, mesh.faces, np.eye(4))


@pytest.fixture(scope="module")
def shapes():
    return augment_shapes(SCANS, DEFINITION, AugmentationConfig(per_shape=6, mix_grid=40))


def test_every_shape_is_closed_outward_and_centred(shapes):
    assert len(shapes) == 12
    for mesh in shapes:
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
        centre = 0.5 * (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0))
        np.testing.assert_allclose(centre, 0.0, atol=1e-9)


def test_sizes_stay_in_the_species_ranges_and_the_radius_bound(shapes):
    for mesh in shapes:
        size = _size(mesh)
        low, high = DEFINITION.height_range_m
        assert low - 1e-9 <= size.height_m <= high + 1e-9
        low, high = DEFINITION.diameter_range_m
        assert low - 1e-9 <= size.equatorial_diameter_m <= high + 1e-9
        assert (
            np.linalg.norm(mesh.vertices, axis=1).max() <= 0.95 * DEFINITION.radius_bound_m + 1e-9
        )


def test_the_shapes_differ_from_the_scans_and_from_each_other(shapes):
    volumes = [mesh.volume for mesh in shapes]
    assert len({round(v * 1e9) for v in volumes}) == len(volumes)
    scan_volumes = [scan.volume for scan in SCANS]
    assert min(min(abs(v - s) for s in scan_volumes) for v in volumes) > 1e-9


def test_the_same_seed_gives_the_same_shapes_and_another_seed_others(shapes):
    again = augment_shapes(SCANS, DEFINITION, AugmentationConfig(per_shape=6, mix_grid=40))
    for a, b in zip(shapes, again, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)
    other = augment_shapes(SCANS, DEFINITION, AugmentationConfig(per_shape=6, mix_grid=40, seed=1))
    assert [m.volume for m in shapes] != [m.volume for m in other]


def test_mixtures_lie_between_their_two_shapes():
    config = AugmentationConfig(
        per_shape=8,
        mix_fraction=1.0,
        mix_grid=48,
        scale_spread=0.0,
        max_bow=0.0,
        max_lobe=0.0,
        max_taper=0.0,
    )
    small, large = _ellipsoid((0.012, 0.012, 0.012)), _ellipsoid((0.02, 0.02, 0.02))
    for mesh in augment_shapes([small, large], DEFINITION, config):
        assert small.volume < mesh.volume < large.volume


def test_lobing_keeps_z_and_the_angle_scales_along_rays_and_keeps_orientation():
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.02, 0.02, (2000, 3))

    def lobed(p):
        return lobed_and_tapered(p, lobes=4, amplitude=0.3, phase_rad=0.5, taper=0.2)

    moved = lobed(points)
    np.testing.assert_array_equal(moved[:, 2], points[:, 2])
    angle = np.arctan2(points[:, 1], points[:, 0])
    np.testing.assert_allclose(np.arctan2(moved[:, 1], moved[:, 0]), angle, atol=1e-9)
    # Along a ray from the axis (same angle and z) the distance grows strictly: one-to-one.
    # The map scales z by the cloud's z range, so the ray is mapped together with the cloud.
    x, y, z = points[0]
    ray = np.column_stack([np.linspace(0.1, 1.0, 50) * x, np.linspace(0.1, 1.0, 50) * y])
    ray = np.column_stack([ray, np.full(50, z)])
    radius = np.linalg.norm(lobed(np.vstack([ray, points]))[:50, :2], axis=1)
    assert np.all(np.diff(radius) > 0)
    # A positive Jacobian determinant everywhere (central differences): no fold, no flip.
    h = 1e-7
    for point in points[:200]:
        columns = []
        for axis in range(3):
            step = np.zeros(3)
            step[axis] = h
            both = lobed(np.vstack([point + step, point - step, points]))
            columns.append((both[0] - both[1]) / (2 * h))
        assert np.linalg.det(np.array(columns).T) > 0


@pytest.mark.parametrize(
    "field, value",
    [("per_shape", -1), ("max_lobe", 0.6), ("mix_fraction", 1.5), ("mix_grid", 8)],
)
def test_impossible_settings_are_refused(field, value):
    with pytest.raises(InvalidArgumentError) as error:
        augment_shapes(SCANS, DEFINITION, AugmentationConfig(**{field: value}))
    assert error.value.reason == "BAD_ARG" and field in error.value.message


def test_training_with_augmentation_records_it_in_the_prior(tmp_path, monkeypatch):
    from completer_fixtures import TINY_ARCHITECTURE, tiny_training_config

    from fruitmap.priors.train import train_prior

    monkeypatch.setenv("FRUITMAP_CACHE", str(tmp_path / "cache"))
    config = AugmentationConfig(per_shape=2, mix_grid=32)
    prior = train_prior(
        "plum",
        SCANS,
        source="test",
        config=dataclasses.replace(tiny_training_config(), epochs=2),
        architecture=TINY_ARCHITECTURE,
        progress=False,
        definition=DEFINITION,
        augmentation=config,
    )
    assert prior.training["given_shapes"] == 2 and prior.training["shapes"] == 6
    assert prior.training["augmentation"]["per_shape"] == 2
    assert prior.training_latents.shape == (6, 32)


def test_augmentation_without_a_definition_is_refused(tmp_path, monkeypatch):
    from fruitmap.priors.train import train_prior

    monkeypatch.setenv("FRUITMAP_CACHE", str(tmp_path / "cache"))
    with pytest.raises(InvalidArgumentError) as error:
        train_prior(
            "unknown_fruit",
            SCANS,
            source="test",
            radius_bound_m=0.04,
            clamp_distance_m=0.05,
            progress=False,
            augmentation=AugmentationConfig(per_shape=1),
        )
    assert error.value.reason == "BAD_ARG" and "definition" in error.value.message
