"""The species one mapper knows: the shipped definitions plus the extra ones it is given.

The mapper reads three per-species values from species definitions (fruitmap.species_definition):
which species a segmenter class means (frame.py), the tracker's largest fruit height
(tracking/projective_iou.py) and the radius bound of a fruit's depth band (map/fruit_pixels.py).
A completer learns a species it does not ship from its prior files; a mapper is not told which
priors its completers serve, so it is given the same definitions: the prior files themselves
(`--priors-dir DIR`) or definition files (`--species-definition FILE`). Each Mapper reads the
table it was constructed with; the default is the shipped species alone.

Precedence: the shipped definitions < those of a priors folder < definition files; an extra
definition of a shipped species' name replaces it. Two different definitions of one name in
definition files are DUPLICATE_SPECIES; two priors of one species in a folder DUPLICATE_PRIOR
(the completer's rule for the same folder).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType

from fruitmap.errors import InvalidArgumentError, look_up
from fruitmap.species import SPECIES, species_by_class
from fruitmap.species_definition import BAD_DEFINITION, SpeciesDefinition, read_definition

_log = logging.getLogger(__name__)

DUPLICATE_SPECIES = "DUPLICATE_SPECIES"


class SpeciesTable:
    """Species name -> definition, and the per-species values the mapper reads from them."""

    def __init__(self, definitions: Iterable[SpeciesDefinition] = ()):
        table: dict[str, SpeciesDefinition] = {}
        for definition in definitions:
            table[definition.name] = definition  # a later one of a name replaces, in place
        self._definitions = MappingProxyType(table)
        # A class two species claim stays the first one's (the shipped species come first).
        self._class_species = MappingProxyType(species_by_class(table.values()))
        for definition in table.values():
            for name in definition.class_names:
                if self._class_species[name] != definition.name:
                    _log.warning(
                        "segmenter class %r of species %s already means %s; kept",
                        name,
                        definition.name,
                        self._class_species[name],
                    )

    @classmethod
    def shipped(cls) -> SpeciesTable:
        """The shipped species alone (fruitmap/species_definitions/)."""
        return cls(SPECIES.values())

    def with_extra(self, extra: Iterable[SpeciesDefinition]) -> SpeciesTable:
        """This table with `extra` added; one of a name already here replaces it."""
        return SpeciesTable([*self._definitions.values(), *extra])

    @property
    def definitions(self) -> Mapping[str, SpeciesDefinition]:
        return self._definitions

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._definitions)

    @property
    def class_species(self) -> Mapping[str, str]:
        """{segmenter class name: species} (fruitmap.species.species_by_class)."""
        return self._class_species

    @property
    def max_fruit_height_m(self) -> dict[str, float]:
        """{species: largest plausible fruit height}, for the tracker's second stage."""
        return {name: d.height_range_m[1] for name, d in self._definitions.items()}

    def definition(self, species: str) -> SpeciesDefinition:
        """The definition of `species`; NotFoundError UNKNOWN_SPECIES names the known ones."""
        return look_up(
            self._definitions,
            species,
            f"species {species!r} is not one this mapper knows; known species",
            reason="UNKNOWN_SPECIES",
        )

    def radius_bound_m(self, species: str) -> float:
        return self.definition(species).radius_bound_m

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SpeciesTable):
            return NotImplemented
        return dict(self._definitions) == dict(other._definitions)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"SpeciesTable({', '.join(self._definitions)})"


def definitions_from_files(paths: Iterable[str | Path]) -> list[SpeciesDefinition]:
    """The definitions in files `paths` (YAML or JSON; BAD_SPECIES_DEFINITION naming a bad
    one); the same definition twice is one, two different ones of a name DUPLICATE_SPECIES."""
    found: dict[str, tuple[SpeciesDefinition, Path]] = {}
    for path in map(Path, paths):
        definition = read_definition(path)
        earlier = found.get(definition.name)
        if earlier is not None and earlier[0] != definition:
            raise InvalidArgumentError(
                f"species definitions {earlier[1]} and {path} define {definition.name} "
                "differently; give one",
                reason=DUPLICATE_SPECIES,
                metadata={"species": definition.name, "files": f"{earlier[1]}, {path}"},
            )
        found[definition.name] = (definition, path)
    return [definition for definition, _ in found.values()]


def definitions_from_priors_dir(
    folder: str | Path,
) -> tuple[list[SpeciesDefinition], dict[str, Path]]:
    """(the definitions the *.pt prior files of `folder` carry, {species: file} of the priors
    that carry none and whose species is not shipped either). Only the definitions are used:
    the files are read on the CPU; a bad one is the prior file's error naming it."""
    from fruitmap.completer.prior_store import priors_in

    definitions: dict[str, SpeciesDefinition] = {}
    undefined: dict[str, Path] = {}
    # The completer's rule for the same folder (DUPLICATE_PRIOR), from the same function.
    for prior, path in priors_in(folder).values():
        if prior.definition is None:
            undefined[prior.species] = path
        else:
            definitions[prior.species] = prior.definition
    return list(definitions.values()), undefined


def mapper_species(
    definition_files: Sequence[str | Path] = (), priors_dir: str | Path = ""
) -> SpeciesTable:
    """The shipped species, then the definitions in the prior files of `priors_dir`, then
    those of `definition_files` (a later definition of a name replaces an earlier one)."""
    from_priors, undefined = definitions_from_priors_dir(priors_dir) if priors_dir else ([], {})
    from_files = definitions_from_files(definition_files)
    given = {d.name for d in from_files}
    for species, path in undefined.items():
        if species not in given:
            raise InvalidArgumentError(
                f"prior file {path}: species {species} has no definition (none in the file, "
                "none shipped); give one with --species-definition",
                reason=BAD_DEFINITION,
                metadata={"source": f"prior file {path}", "species": species},
            )
    table = SpeciesTable.shipped().with_extra([*from_priors, *from_files])
    if from_priors or from_files:
        _log.info(
            "species: %s (from prior files: %s; from definition files: %s)",
            ", ".join(table.names),
            ", ".join(d.name for d in from_priors) or "none",
            ", ".join(d.name for d in from_files) or "none",
        )
    return table
