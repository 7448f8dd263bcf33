"""The container image and the Kubernetes manifests start servers with options that exist."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from fruitmap.cli.main import build_parser

DOCKER = Path(__file__).resolve().parent.parent / "docker"


def _manifest_args() -> list[tuple[str, list[str]]]:
    found = []
    for manifest in sorted((DOCKER / "k8s").glob("*.yaml")):
        for document in yaml.safe_load_all(manifest.read_text()):
            spec = (document or {}).get("spec", {}).get("template", {}).get("spec", {})
            for container in spec.get("containers", []):
                found.append((f"{manifest.name}:{container['name']}", container["args"]))
    return found


def _dockerfile_cmd() -> list[str]:
    match = re.search(r"^CMD (\[.*\])$", (DOCKER / "Dockerfile").read_text(), re.MULTILINE)
    return yaml.safe_load(match.group(1))


@pytest.mark.parametrize(
    ("where", "args"),
    [*_manifest_args(), ("Dockerfile", _dockerfile_cmd())],
    ids=lambda x: x if isinstance(x, str) else None,
)
def test_every_server_command_parses_and_serves_the_network(where, args):
    parsed = build_parser().parse_args(args)  # exits (SystemExit) on an unknown option
    assert parsed.host == "0.0.0.0", f"{where}: a container must bind all interfaces"


def test_the_manifests_leave_time_for_drain_and_grace():
    for manifest in sorted((DOCKER / "k8s").glob("*.yaml")):
        for document in yaml.safe_load_all(manifest.read_text()):
            spec = (document or {}).get("spec", {}).get("template", {}).get("spec", {})
            if spec.get("containers"):
                # Default drain 5 s + grace (10 s, or the manifest's own) must end before SIGKILL.
                assert spec.get("terminationGracePeriodSeconds", 30) > 5 + 20, manifest.name
