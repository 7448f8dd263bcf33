"""requirements.lock agrees with pyproject.toml, and the environment was installed from it."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import platform
import re
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
# Installed by scripts/setup.sh before the lock (the CPU build; design brief, field notes).
NOT_LOCKED = {"torch"}
# Where scripts/setup.sh installs from the lock (elsewhere from pyproject.toml's ranges).
LOCKED_PLATFORM = (
    sys.platform == "linux" and platform.machine() == "x86_64" and sys.version_info[:2] == (3, 11)
)


def _locked() -> dict[str, str]:
    """{canonical name: version} of the lock's pins; each must carry at least one hash."""
    pins: dict[str, str] = {}
    hashed: set[str] = set()
    name = None
    for line in LOCK.read_text().splitlines():
        match = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", line)
        if match:
            name = canonicalize_name(match.group(1))
            assert name not in pins, f"{name} is pinned twice"
            pins[name] = match.group(2)
        elif name and line.strip().startswith("--hash=sha256:"):
            hashed.add(name)
    assert not set(pins) - hashed, f"pins without a hash: {sorted(set(pins) - hashed)}"
    return pins


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    listed = project["dependencies"] + project["optional-dependencies"]["dev"]
    return [Requirement(text) for text in listed]


def test_every_dependency_is_locked_at_a_version_its_range_admits():
    locked = _locked()
    for requirement in _requirements():
        name = canonicalize_name(requirement.name)
        if name in NOT_LOCKED:
            assert name not in locked
            continue
        assert name in locked, f"{name} is in pyproject.toml but not in requirements.lock"
        assert requirement.specifier.contains(locked[name], prereleases=True), (
            f"{name}=={locked[name]} is outside pyproject.toml's {requirement.specifier}"
        )


def test_the_lock_was_made_from_the_current_dependency_lists():
    spec = importlib.util.spec_from_file_location(
        "dependencies_digest", ROOT / "scripts" / "dependencies_digest.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    recorded = re.search(r"^# dependencies-sha256: (\w+)$", LOCK.read_text(), re.MULTILINE)
    assert recorded, "requirements.lock has no dependencies-sha256 line: run scripts/lock.sh"
    assert recorded.group(1) == module.dependencies_digest(), (
        "pyproject.toml's dependencies changed since requirements.lock was made: "
        "run 'bash scripts/lock.sh' and commit requirements.lock"
    )


@pytest.mark.skipif(
    not LOCKED_PLATFORM, reason="requirements.lock is for CPython 3.11 on x86_64 Linux only"
)
def test_the_environment_holds_the_locked_versions():
    mismatched = {}
    for name, version in _locked().items():
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            installed = None
        if installed != version:
            mismatched[name] = (version, installed)
    assert not mismatched, (
        "installed versions differ from requirements.lock (locked, installed): "
        f"{mismatched}; run 'make setup'"
    )
