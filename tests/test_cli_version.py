"""`fruitmap --version` and the package layout."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import fruitmap

ROOT = Path(__file__).resolve().parents[1]


def test_version_prints_package_and_api_versions():
    result = subprocess.run(
        [sys.executable, "-m", "fruitmap.cli.main", "--version"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert f"fruitmap {fruitmap.__version__}" in result.stdout
    assert "fruitmap.v1.CompleterService" in result.stdout
    assert "fruitmap.v1.MapperService" in result.stdout
    assert re.search(r"grpcio \d+\.\d+", result.stdout)


def test_console_script_is_installed():
    script = Path(sys.executable).parent / "fruitmap"
    result = subprocess.run([str(script), "--version"], capture_output=True, text=True, check=True)
    assert result.stdout.startswith("fruitmap ")


def test_every_package_folder_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = set()
    for package, folder in config["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            relative = init.parent.relative_to(ROOT / folder)
            found.add(".".join([package, *relative.parts]))
    assert found <= listed, f"add to pyproject packages: {sorted(found - listed)}"
