"""`fruitmap bench mapper` end to end on a tiny row: embedded and through a real server."""

from __future__ import annotations

import json

import pytest

from fruitmap.cli.main import main
from fruitmap.synth.pipeline import SynthConfig, generate_sequence


@pytest.fixture(scope="module")
def row(tmp_path_factory):
    folder = tmp_path_factory.mktemp("row") / "seq"
    generate_sequence(SynthConfig(out=folder, n_fruits=2, n_frames=24, seed=3))
    return folder


def test_the_benchmark_maps_the_row_embedded_and_through_a_server(row, tmp_path, capsys):
    out = tmp_path / "bench"
    code = main(
        ["bench", "mapper", "--dataset", str(row), "--repeats", "1", "--grpc", "--robots", "2",
         "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    document = json.loads((out / "mapper.json").read_text())
    assert document["frames"] == 24 and document["git_commit"]
    (run,) = document["runs"]
    assert run["fps"] > 0 and run["cpu_ms_per_frame"] > 0
    # one robot, then two at once, each integrated every frame (fps counts integrated frames)
    assert len(document["grpc_fps"]) == 1 and document["grpc_fps"][0] > 0
    assert len(document["robots_fps"]) == 1 and len(document["robots_fps"][0]) == 2
    assert all(f > 0 for f in document["robots_fps"][0])
    # the server did the mapping: it used more CPU per frame than the client that sent frames
    assert document["median_grpc_server_cpu_ms"] > document["median_grpc_client_cpu_ms"] >= 0
    table = (out / "mapper.md").read_text()
    assert "one robot through a mapper server" in table and "robot client" in table
    assert table in capsys.readouterr().out
