"""The fault drills at a small scale, against real servers in their own processes: a mapper
killed mid-stream, a completer killed mid-request, every worker down for a while, malformed
frames in a valid stream (docs/operations.md runs them at full scale)."""

from __future__ import annotations

import pytest

from fruitmap.evaluation import drills
from fruitmap.synth.pipeline import SynthConfig, generate_sequence

DONE = {"completed", "implausible"}


@pytest.fixture(scope="module")
def row(tmp_path_factory):
    folder = tmp_path_factory.mktemp("drill") / "seq"
    generate_sequence(SynthConfig(out=folder, n_fruits=3, n_frames=40, seed=4))
    return folder


def _all_done(statuses: dict) -> bool:
    return set(statuses) <= DONE and sum(statuses.values()) > 0


def test_a_mapper_killed_mid_stream_ends_with_the_fruits_of_an_uninterrupted_run(row):
    result = drills.mapper_kills(row, kills=1, seed=1, checkpoint_every=8)
    assert result["kills"] == 1 and result["reconnects"] == 1
    assert result["lost"] == result["duplicated_or_extra"] == 0
    assert result["fruits_with_other_detections"] == 0
    assert result["fruits"] == result["reference_fruits"] >= 2
    assert _all_done(result["statuses"]), result["statuses"]


def test_a_completer_killed_mid_request_loses_no_fruit(row):
    result = drills.completer_kills(row, kills=1, restart_after_s=0.5)
    assert result["kills"] == 1
    assert _all_done(result["statuses"]), result["statuses"]


def test_ingest_goes_on_while_every_worker_is_down_and_all_completes_after(row):
    result = drills.workers_down(row, down_s=3.0, at_fraction=0.2)
    assert _all_done(result["statuses"]), result["statuses"]
    # Frames kept being integrated while no worker was up.
    assert result["frames_integrated_while_down"] > 0


def test_malformed_frames_are_each_rejected_and_leave_the_map_of_a_clean_run(row):
    result = drills.malformed_frames(row, count=80, seed=2)
    assert result["rejected"] == result["rejected_with_reason"] == 80
    assert result["malformed_integrated"] == 0
    assert result["map_equals_clean_run"] and result["fruits"] >= 2
