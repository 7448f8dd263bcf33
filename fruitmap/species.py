"""The fruit species fruitmap knows, with the per-species constants the method uses.

Each species is a definition file (fruitmap.species_definition) in fruitmap/species_definitions/:
the two of the paper ship with the package. Sizes from the design brief (Sec. 3), which takes
them from the paper's reference code; each definition also says which completion parameters it
sets differently from the defaults of `fruitmap.completer.parameters` (the decision records in
docs/decisions/ give the reasons). A prior file carries its own definition, so a species that
is not shipped is served from its prior file (fruitmap.priors.prior).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from fruitmap.errors import look_up
from fruitmap.species_definition import SpeciesDefinition, read_definition

# The constants of one species (the name callers used before species were data).
SpeciesInfo = SpeciesDefinition

DEFINITIONS_DIR = Path(__file__).resolve().parent / "species_definitions"
# The paper's species first, in its order (tables and docs list them so), then any others.
_PAPER_ORDER = ("sweet_pepper", "strawberry")


def shipped_definitions() -> dict[str, SpeciesDefinition]:
    """{name: definition} of the definition files shipped in the package."""
    definitions = {}
    paths = sorted(DEFINITIONS_DIR.glob("*.yaml"))
    paths.sort(key=lambda p: _PAPER_ORDER.index(p.stem) if p.stem in _PAPER_ORDER else 99)
    for path in paths:
        definition = read_definition(path)
        definitions[definition.name] = definition
    return definitions


SPECIES: dict[str, SpeciesInfo] = shipped_definitions()

# Disjoint seed ranges, so that no shape used to train a prior is ever used to evaluate it.
TRAINING_SEEDS = range(0, 1_000_000)
HELD_OUT_SEEDS = range(1_000_000, 2_000_000)
SCENE_SEEDS = range(2_000_000, 3_000_000)


def species_info(name: str) -> SpeciesInfo:
    """The constants of shipped species `name`; NotFoundError names the known species."""
    return look_up(
        SPECIES, name, f"unknown species {name!r}; known species", reason="UNKNOWN_SPECIES"
    )


def species_by_class(definitions: Iterable[SpeciesDefinition]) -> dict[str, str]:
    """{segmenter class name: species} of `definitions`; a class two of them claim is the
    first one's (their order decides, so the shipped ones can be listed first)."""
    table: dict[str, str] = {}
    for definition in definitions:
        for class_name in definition.class_names:
            table.setdefault(class_name, definition.name)
    return table
