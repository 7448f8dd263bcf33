"""The one model of the completion parameters, and what is derived from it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from google.protobuf.descriptor import FieldDescriptor

from fruitmap.completer.parameters import (
    PRESETS,
    CompletionParams,
    checked_params,
    markdown_table,
    range_text,
)
from fruitmap.completer.request_codec import (
    OVERRIDABLE_PARAMETERS,
    params_from_proto,
    params_to_proto,
)
from fruitmap.errors import InvalidArgumentError
from fruitmap.v1 import completer_pb2

ROOT = Path(__file__).resolve().parents[1]


def test_every_api_parameter_is_a_model_field_of_the_same_type() -> None:
    descriptor = completer_pb2.CompletionParameters.DESCRIPTOR
    kinds = {FieldDescriptor.TYPE_DOUBLE: float, FieldDescriptor.TYPE_UINT32: int}
    kinds[FieldDescriptor.TYPE_BOOL] = bool
    for field in descriptor.fields:
        assert OVERRIDABLE_PARAMETERS.get(field.name) is kinds[field.type], field.name
    assert set(OVERRIDABLE_PARAMETERS) == set(descriptor.fields_by_name)


def test_every_field_has_a_description_and_numbers_a_range() -> None:
    for name, info in CompletionParams.model_fields.items():
        assert info.description, name
        if info.annotation is not bool:
            assert range_text(name), name
            checked_params({name: info.default})  # the default is inside its own range


def test_only_the_fields_given_are_overrides() -> None:
    params = CompletionParams(ray_samples=30)
    assert params.overrides() == {"ray_samples": 30}
    assert params.updated(seed=3).overrides() == {"ray_samples": 30, "seed": 3}
    # A field given its default value is still the caller's choice (e.g. the paper's w_r).
    assert PRESETS["paper"].overrides()["latent_weight"] == CompletionParams().latent_weight


@pytest.mark.parametrize(
    ("values", "field", "text"),
    [
        ({"max_iterations": 0}, "parameters.max_iterations", "outside [1, 1000]"),
        ({"occlusion_threshold_m": 0.0}, "parameters.occlusion_threshold_m", "outside (0.0, 1.0]"),
        ({"mask_weight": float("nan")}, "parameters.mask_weight", "outside [0.0, 1000000.0]"),
        ({"seed": 2**32}, "parameters.seed", "outside [0, 4294967295]"),
        ({"no_such": 1}, "parameters.no_such", "no such parameter"),
    ],
)
def test_out_of_range_values_name_their_field(values, field, text) -> None:
    with pytest.raises(InvalidArgumentError) as caught:
        checked_params(values)
    assert caught.value.reason == "BAD_PARAMETER"
    assert caught.value.metadata["field"] == field
    assert text in str(caught.value)


def test_a_parameter_the_api_cannot_carry_is_not_dropped_silently() -> None:
    assert "view_consistency" not in OVERRIDABLE_PARAMETERS
    with pytest.raises(InvalidArgumentError) as caught:
        params_to_proto(CompletionParams(view_consistency=True))
    assert caught.value.metadata["field"] == "parameters.view_consistency"


def test_unset_fields_stay_unset_over_the_wire() -> None:
    back = params_from_proto(params_to_proto(CompletionParams(latent_weight=3e-5)))
    assert back.overrides() == {"latent_weight": 3e-5}


def test_the_parameter_table_of_the_docs_is_the_models() -> None:
    """Regenerate with `.venv/bin/python -m fruitmap.completer.parameters`."""
    text = (ROOT / "docs" / "completer.md").read_text()
    found = re.search(r"<!-- parameters -->\n(.*?)<!-- /parameters -->", text, re.S)
    assert found, "docs/completer.md lost its parameter table markers"
    assert found.group(1) == markdown_table()
