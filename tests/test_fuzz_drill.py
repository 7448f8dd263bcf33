"""The fuzz drill in the test suite: 3000 malformed requests of seven kinds (field corruptions,
bit flips, truncations, random bytes, wire-format traps, oversized fields, out-of-range
parameters) to one completer worker in its own process. None may be a server fault (INTERNAL,
UNKNOWN), the process must survive SERVING, and its log must stay within the rejection log's
rate (fruitmap.rpc.status: ten lines a second)."""

from __future__ import annotations

import pytest
from completer_fixtures import sphere_input, train_tiny_prior

from fruitmap.completer.request_codec import request_from_input
from fruitmap.evaluation.completer_fuzz import fuzz_worker
from fruitmap.evaluation.malformed_requests import KINDS
from fruitmap.rpc.local_server import LocalServer
from fruitmap.rpc.status import MAX_LOG_CHARS

REQUESTS = 3000
CLIENTS = 8
# fruitmap.rpc.status writes at most this many rejection lines a second.
REJECTION_LINES_PER_S = 10
# Allowed answers: the client's faults, a busy worker, and a deadline passed by a request that
# was valid but asked for long work (each call has 5 s).
CLIENT_OUTCOMES = {
    "OK",
    "INVALID_ARGUMENT",
    "NOT_FOUND",
    "FAILED_PRECONDITION",
    "RESOURCE_EXHAUSTED",
    "DEADLINE_EXCEEDED",
}


# The valid request's fit: about 15 ms instead of 150 ms, so that the tenth or so of the
# requests that pass validation (and run a completion) stay cheap.
CHEAP_FIT = {
    "max_iterations": 1,
    "rotation_hypotheses": 1,
    "restart_below_coverage": 0.0,
    "mesh_resolution_m": 0.01,
    "foreground_pixels": 20,
    "background_pixels": 20,
    "ray_samples": 4,
}


@pytest.fixture(scope="module")
def drill(tmp_path_factory):
    prior_file = tmp_path_factory.mktemp("prior") / "strawberry.pt"
    train_tiny_prior(prior_file)
    valid = request_from_input(sphere_input(**CHEAP_FIT), request_id="fuzz")
    # One slot per client: a busy worker answers before it validates.
    env = {
        "FRUITMAP_COMPLETER_MAX_CONCURRENT_REQUESTS": str(CLIENTS),
        "FRUITMAP_COMPLETER_TORCH_THREADS": "1",
        "OMP_NUM_THREADS": "1",
    }
    with LocalServer("completer", ["--prior", str(prior_file)], env=env) as server:
        yield fuzz_worker(server, valid, requests=REQUESTS, seed=0, clients=CLIENTS)


def test_no_request_is_a_server_fault_and_every_one_is_answered(drill):
    assert sum(drill["codes"].values()) == REQUESTS
    assert set(drill["codes"]) <= CLIENT_OUTCOMES, drill["codes"]
    assert drill["server_faults"] == 0


def test_the_drill_reaches_every_kind_and_most_are_refused_with_a_reason(drill):
    assert set(drill["codes_by_kind"]) == set(KINDS)
    assert drill["codes"]["INVALID_ARGUMENT"] > REQUESTS / 2
    # Refusals from the transport, the decoder, the codec's limits and its field checks.
    assert {"UNDECODABLE_REQUEST", "IMAGE_TOO_LARGE", "BAD_PARAMETER", "BAD_SHAPE"} <= set(
        drill["reasons"]
    )


def test_the_worker_survives_serving_and_still_completes(drill):
    assert drill["process_running"]
    assert drill["health_after"] == "SERVING"
    assert drill["valid_request_completes"]


def test_the_log_stays_within_the_rejection_rate(drill):
    # Ten lines a second over the drill, plus a few of other kinds (the summary of dropped ones
    # rides on the next line); each line at most MAX_LOG_CHARS of message plus its frame.
    max_lines = REJECTION_LINES_PER_S * (drill["wall_s"] + 2) + 20
    assert drill["log_lines"] <= max_lines
    assert drill["log_bytes"] <= max_lines * (MAX_LOG_CHARS + 300)
