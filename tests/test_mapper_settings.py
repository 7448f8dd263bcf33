"""MapSettings: ranges, the typed errors of bad values, and the docs' table kept in step."""

from __future__ import annotations

from pathlib import Path

import pytest

from fruitmap.errors import InvalidArgumentError
from fruitmap.mapper.settings import MapSettings, map_settings, parse_map_params, settings_table

DOCS = Path(__file__).resolve().parents[1] / "docs" / "mapper.md"


def test_the_docs_list_every_setting_with_its_default_and_range():
    assert settings_table() in DOCS.read_text(), "docs/mapper.md: paste settings_table() again"


def test_values_from_the_command_line_are_parsed_and_checked():
    settings = map_settings(**parse_map_params(["fruit_voxel_m=0.005", "views=3"]))
    assert settings.fruit_voxel_m == 0.005 and settings.views == 3
    assert MapSettings().depth_range_m == (0.25, 1.3)
    with pytest.raises(InvalidArgumentError) as error:
        map_settings(views=-1)
    assert error.value.reason == "BAD_MAP_SETTING" and "views" in error.value.message
    with pytest.raises(InvalidArgumentError) as error:
        map_settings(min_depth_m=1.5)
    assert "min_depth_m must be below max_depth_m" in error.value.message
    for bad in (["views"], ["=3"], ["no_such_setting=1"]):
        with pytest.raises(InvalidArgumentError) as error:
            parse_map_params(bad)
        assert error.value.reason == "BAD_ARG"
