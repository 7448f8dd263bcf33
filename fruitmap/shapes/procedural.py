"""Procedural fruit shapes by species name: the training shapes of the priors."""

from __future__ import annotations

from collections.abc import Callable

import trimesh

from fruitmap.shapes.strawberry import generate_strawberry
from fruitmap.shapes.sweet_pepper import generate_sweet_pepper
from fruitmap.species import species_info

GENERATORS: dict[str, Callable[[int], trimesh.Trimesh]] = {
    "sweet_pepper": generate_sweet_pepper,
    "strawberry": generate_strawberry,
}


def generate_fruit(species: str, seed: int) -> trimesh.Trimesh:
    """Fruit `seed` of `species` in the object frame; NotFoundError for an unknown species."""
    species_info(species)  # raises NotFoundError naming the known species
    return GENERATORS[species](seed)
