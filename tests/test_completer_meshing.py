"""Coarse-to-fine meshing gives the dense grid's marching-cubes mesh (to float32 rounding), in
less time."""

from __future__ import annotations

import numpy as np
import pytest

from fruitmap.completer.meshing import MAX_GRID_NODES, check_resolution, mesh_from_sdf
from fruitmap.errors import FittingError, InvalidArgumentError
from fruitmap.priors.meshing import mesh_from_latent
from fruitmap.priors.prior import load_prior
from fruitmap.species import species_info

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


@pytest.mark.parametrize("species", ["sweet_pepper", "strawberry"])
@pytest.mark.parametrize("fine", [False, True], ids=["R/20", "species_default"])
def test_same_mesh_as_the_dense_grid(species: str, fine: bool) -> None:
    """R/20: one refinement level; the species' default step (2 mm / 1 mm): two levels."""
    prior = load_prior(species)
    resolution = species_info(species).mesh_resolution_m if fine else prior.radius_bound_m / 20.0
    for latent in (prior.latent_mean, prior.training_latents[7]):
        dense = mesh_from_latent(prior, latent, resolution)
        sparse = mesh_from_sdf(
            prior.decoder,
            latent,
            radius_m=prior.radius_bound_m,
            clamp_m=prior.clamp_distance_m,
            resolution_m=resolution,
        )
        assert len(sparse.vertices) == len(dense.vertices) > 100
        # Marching cubes returns float32 vertices in its grid's frame; the sparse path's grid is
        # the box around the surface, so they round differently (~1e-8 m).
        np.testing.assert_allclose(
            np.sort(sparse.vertices, axis=0), np.sort(dense.vertices, axis=0), atol=5e-8
        )
        assert sparse.is_watertight and sparse.volume > 0


def test_a_grid_beyond_the_node_limit_is_refused_with_the_finest_allowed_step() -> None:
    check_resolution(0.08, 0.0005)  # the pepper's +-8 cm at the API's finest step: allowed
    with pytest.raises(InvalidArgumentError) as error:
        check_resolution(0.12, 0.0005)
    assert error.value.reason == "BAD_RESOLUTION"
    suggested = float(error.value.message.split("use ")[1].split(" m")[0])
    check_resolution(0.12, suggested)  # the step the message suggests is accepted
    assert (2 * 0.12 / suggested) ** 3 <= MAX_GRID_NODES


def test_empty_shape_is_a_fitting_error() -> None:
    prior = load_prior("strawberry")

    class Outside:
        def sdf_and_jacobians(self, points, latent):
            n = len(points)
            return np.full(n, 0.05), np.zeros((n, 3)), np.zeros((n, 32))

    with pytest.raises(FittingError):
        mesh_from_sdf(Outside(), prior.latent_mean, radius_m=0.04, clamp_m=0.05, resolution_m=0.004)


def test_nodes_on_the_surface_still_give_a_watertight_float32_world_mesh() -> None:
    """A sphere whose radius is a whole number of steps has grid nodes exactly on it; moved to
    the world (1 m away) and stored as float32, its mesh must stay closed."""
    import trimesh

    from fruitmap.priors.meshing import surface_mesh

    step = 0.002
    axis = step * np.arange(-20, 21)
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    values = np.sqrt(x * x + y * y + z * z) - 10 * step
    mesh = surface_mesh(values, axis[0], step, clamp_m=0.1)
    world = (np.asarray(mesh.vertices) + np.array([0.7, -0.3, 1.1])).astype(np.float32)
    stored = trimesh.Trimesh(vertices=world, faces=mesh.faces, process=True)
    assert stored.is_watertight and stored.volume > 0


def test_the_distance_test_drops_ring_cells_without_changing_the_mesh(monkeypatch) -> None:
    """Ring cells with a corner farther from the surface than the cell's diagonal are not
    refined: fewer decoder queries, the same mesh as with every ring cell refined."""
    from fruitmap.completer import meshing
    from fruitmap.completer.decoder_work import counting

    prior = load_prior("sweet_pepper")
    latent = prior.training_latents[3]
    kwargs = dict(radius_m=prior.radius_bound_m, clamp_m=prior.clamp_distance_m, resolution_m=0.002)
    with counting() as pruned_work:
        pruned = mesh_from_sdf(prior.decoder, latent, **kwargs)
    monkeypatch.setattr(meshing, "LIPSCHITZ_FACTOR", np.inf)
    with counting() as full_work:
        full = mesh_from_sdf(prior.decoder, latent, **kwargs)
    assert pruned_work.forward_points < 0.9 * full_work.forward_points
    assert len(pruned.vertices) == len(full.vertices)
    np.testing.assert_allclose(
        np.sort(pruned.vertices, axis=0), np.sort(full.vertices, axis=0), atol=1e-9
    )
