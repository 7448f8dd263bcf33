"""A species as data: the typed definition file (YAML or JSON) and its validation.

One file per species. The shipped ones are in fruitmap/species_definitions/; a prior file
carries the definition it was trained with (fruitmap.priors.prior). Example (docs/priors.md,
"Species definitions", describes every field):

    name: strawberry
    radius_bound_m: 0.04
    clamp_distance_m: 0.05
    mesh_resolution_m: 0.001
    height_range_m: [0.020, 0.050]
    diameter_range_m: [0.015, 0.055]
    segmenter_classes: [strawberry]
    completer_defaults: {surface_huber_m: 0.003, latent_weight: 0.0002}

A value that cannot describe a fruit (a radius <= 0, min > max, a parameter the completer does
not have, ...) is an InvalidArgumentError with reason BAD_SPECIES_DEFINITION naming the field.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_serializer,
    model_validator,
)

from fruitmap.completer.parameters import CompletionParams
from fruitmap.errors import InvalidArgumentError

BAD_DEFINITION = "BAD_SPECIES_DEFINITION"
DEFINITION_SUFFIXES = (".yaml", ".yml", ".json")

_Length = Annotated[float, Field(gt=0.0, le=1.0)]  # metres; no fruit is a metre across
_Range = tuple[_Length, _Length]
_Factors = tuple[Annotated[float, Field(gt=0.0, le=10.0)], Annotated[float, Field(gt=0.0, le=10.0)]]


class SpeciesDefinition(BaseModel):
    """The per-species constants of the method; lengths in metres."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    # Lower-case snake case, as requests and prior files name species.
    name: str = Field(pattern=r"^[a-z][a-z0-9_]{0,63}$")
    description: str = ""
    # Radius of a sphere around the object-frame origin that holds every fruit of the species.
    radius_bound_m: _Length
    # DeepSDF truncation of the signed distance.
    clamp_distance_m: _Length
    # Marching-cubes grid step of the completed meshes (the range CompletionParams accepts).
    mesh_resolution_m: float = Field(ge=0.0005, le=0.02)
    # Plausible fruit height (along object +z) and equatorial diameter: generators, sanity
    # checks and the plausible Sim(3) scale.
    height_range_m: _Range
    diameter_range_m: _Range
    # The plausible Sim(3) scale is height_range_m x these factors / the prior's mean-shape
    # height (fruitmap.completer.plausibility); the solver may go a little further, to the
    # plausible range x admissible_scale_factors (decision 017).
    plausible_scale_factors: _Factors = (0.85, 1.15)
    admissible_scale_factors: _Factors = (0.75, 1.25)
    # Largest angle between the fruit's +z (towards the peduncle) and world up.
    max_tilt_deg: float = Field(60.0, gt=0.0, le=180.0)
    # The segmenter's class names that mean this species (the name itself always does).
    segmenter_classes: tuple[Annotated[str, Field(min_length=1, max_length=100)], ...] = ()
    # For the fruit's mass from its completed volume; None when not known.
    density_kg_m3: float | None = Field(None, gt=0.0, le=5000.0)
    # The completion parameters this species sets (partial overrides: a request's own settings
    # win over them, they win over the defaults). mesh_resolution_m is set above, not here.
    completer_defaults: CompletionParams = CompletionParams()

    @model_validator(mode="before")
    @classmethod
    def _mesh_step_is_a_top_level_field(cls, data: Any) -> Any:
        """Carries mesh_resolution_m into completer_defaults, where the completer reads it."""
        if not isinstance(data, dict):
            return data
        defaults = data.get("completer_defaults") or {}
        if isinstance(defaults, CompletionParams):
            defaults = defaults.overrides()
        if not isinstance(defaults, dict):
            return data  # the field's own validation says what is wrong
        if "mesh_resolution_m" in defaults:
            raise ValueError(
                "completer_defaults.mesh_resolution_m: set mesh_resolution_m at the top level"
            )
        step = data.get("mesh_resolution_m")
        # Only an in-range step: a bad one is reported once, under its own name.
        if isinstance(step, int | float) and not isinstance(step, bool) and 5e-4 <= step <= 0.02:
            defaults = {**defaults, "mesh_resolution_m": step}
        return {**data, "completer_defaults": defaults}

    @model_validator(mode="after")
    def _values_describe_a_fruit(self) -> SpeciesDefinition:
        for field in ("height_range_m", "diameter_range_m", "plausible_scale_factors"):
            low, high = getattr(self, field)
            if low > high:
                raise ValueError(f"{field}: min {low} > max {high}")
        low, high = self.admissible_scale_factors
        if not low <= 1.0 <= high:
            raise ValueError(
                f"admissible_scale_factors: [{low}, {high}] must widen the plausible range "
                "(min <= 1 <= max)"
            )
        # Inside the radius bound no point is farther than 2 R from the surface, so a larger
        # truncation would never clamp anything.
        if self.clamp_distance_m > 2.0 * self.radius_bound_m:
            raise ValueError(
                f"clamp_distance_m: {self.clamp_distance_m} exceeds 2 x radius_bound_m "
                f"({2.0 * self.radius_bound_m:g}), the largest distance inside the bound"
            )
        if self.mesh_resolution_m >= self.radius_bound_m:
            raise ValueError(
                f"mesh_resolution_m: {self.mesh_resolution_m} is not below radius_bound_m "
                f"{self.radius_bound_m}"
            )
        for field in ("height_range_m", "diameter_range_m"):
            if getattr(self, field)[1] > 2.0 * self.radius_bound_m:
                raise ValueError(
                    f"{field}: max {getattr(self, field)[1]} does not fit in the radius bound "
                    f"(diameter {2.0 * self.radius_bound_m:g})"
                )
        return self

    @field_serializer("completer_defaults")
    def _only_the_overrides(self, params: CompletionParams) -> dict[str, Any]:
        overrides = params.overrides()
        overrides.pop("mesh_resolution_m", None)
        return overrides

    @property
    def class_names(self) -> tuple[str, ...]:
        """Every segmenter class name that means this species, its own name first."""
        return (self.name, *(c for c in self.segmenter_classes if c != self.name))

    def document(self) -> dict[str, Any]:
        """The definition as its file holds it (plain JSON types)."""
        return self.model_dump(mode="json")

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.document(), sort_keys=False)

    def to_json(self) -> str:
        return json.dumps(self.document(), sort_keys=False)

    def with_values(self, **values: Any) -> SpeciesDefinition:
        """A copy with `values` replaced, validated again."""
        return parse_definition({**self.document(), **values}, source=f"species {self.name}")


def parse_definition(data: Any, *, source: str) -> SpeciesDefinition:
    """The definition in `data` (a mapping); BAD_SPECIES_DEFINITION naming `source` and the
    fields that are wrong."""
    if not isinstance(data, dict):
        raise InvalidArgumentError(
            f"{source}: a species definition is a mapping of fields, got {type(data).__name__}",
            reason=BAD_DEFINITION,
            metadata={"source": source},
        )
    try:
        return SpeciesDefinition.model_validate(data)
    except ValidationError as error:
        problems = [_problem(e) for e in error.errors()]
        fields = ", ".join(field for field, _ in problems)
        raise InvalidArgumentError(
            f"{source}: invalid species definition: "
            + "; ".join(f"{field}: {text}" if field else text for field, text in problems),
            reason=BAD_DEFINITION,
            metadata={"source": source, "field": fields},
        ) from None


def _problem(error: dict) -> tuple[str, str]:
    """(field path, message) of one pydantic error; a model-level check names its field in the
    message ("height_range_m: min ... > max ...")."""
    field = ".".join(str(part) for part in error["loc"])
    message = str(error["msg"]).removeprefix("Value error, ")
    if not field and ":" in message:
        field, message = (part.strip() for part in message.split(":", 1))
    if error["type"] == "extra_forbidden":
        message = "no such field" if "." not in field else "no such completer parameter"
    return field, message


def read_definition(path: str | Path) -> SpeciesDefinition:
    """The definition in file `path` (.yaml, .yml or .json)."""
    path = Path(path)
    if not path.is_file():
        raise InvalidArgumentError(
            f"species definition {path}: no such file", reason=BAD_DEFINITION
        )
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (OSError, UnicodeDecodeError, ValueError, yaml.YAMLError) as error:
        raise InvalidArgumentError(
            f"species definition {path}: cannot be read ({error})", reason=BAD_DEFINITION
        ) from None
    return parse_definition(data, source=f"species definition {path}")


def write_definition(definition: SpeciesDefinition, path: str | Path) -> Path:
    """Writes `definition` as YAML (JSON for a .json path); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = definition.to_json() + "\n" if path.suffix.lower() == ".json" else definition.to_yaml()
    path.write_text(text)
    return path
