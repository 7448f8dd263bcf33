"""Settings precedence: defaults < config file < environment < flags; bad values are named."""

from __future__ import annotations

import pytest

from fruitmap.config import CompleterSettings, MapperSettings, load_settings
from fruitmap.errors import InvalidArgumentError


def test_precedence(tmp_path, monkeypatch):
    config = tmp_path / "c.yaml"
    config.write_text(
        "completer:\n  port: 1111\n  max_concurrent_requests: 3\nmapper:\n  port: 2222\n"
    )
    assert load_settings(CompleterSettings).port == 50051
    from_file = load_settings(CompleterSettings, str(config))
    assert (from_file.port, from_file.max_concurrent_requests) == (1111, 3)
    assert load_settings(MapperSettings, str(config)).port == 2222
    monkeypatch.setenv("FRUITMAP_COMPLETER_PORT", "3333")
    assert load_settings(CompleterSettings, str(config)).port == 3333
    assert load_settings(CompleterSettings, str(config), port=4444).port == 4444
    assert load_settings(CompleterSettings, str(config), port=None).port == 3333


def test_bad_values_and_files_are_rejected(tmp_path):
    with pytest.raises(InvalidArgumentError, match="port"):
        load_settings(CompleterSettings, port=70000)
    bad = tmp_path / "bad.yaml"
    bad.write_text("completer:\n  no_such_setting: 1\n")
    with pytest.raises(InvalidArgumentError, match="no_such_setting"):
        load_settings(CompleterSettings, str(bad))
    with pytest.raises(InvalidArgumentError, match="config file"):
        load_settings(CompleterSettings, str(tmp_path / "missing.yaml"))
