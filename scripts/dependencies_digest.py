"""Prints the sha256 of pyproject.toml's dependency lists (runtime and dev extras).

requirements.lock records it (scripts/lock.sh), and tests/test_dependency_lock.py compares it
with the current pyproject.toml: an edited dependency list with a stale lock fails the suite.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def dependencies_digest(pyproject: Path = PYPROJECT) -> str:
    project = tomllib.loads(pyproject.read_text())["project"]
    lists = {
        "dependencies": sorted(project.get("dependencies", [])),
        "dev": sorted(project.get("optional-dependencies", {}).get("dev", [])),
    }
    return hashlib.sha256(json.dumps(lists, sort_keys=True).encode()).hexdigest()


if __name__ == "__main__":
    print(dependencies_digest())
