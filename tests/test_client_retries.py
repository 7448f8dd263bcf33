"""Client retries: a time budget, full jitter above the server's hint, fail fast when no worker
answers; and under load every request completes, only later."""

from __future__ import annotations

import random
import socket
import threading
from concurrent.futures import ThreadPoolExecutor

import grpc
import pytest
from completer_fixtures import SPECIES, sphere_input, train_tiny_prior

from fruitmap import errors
from fruitmap.clients.completer_client import CompleterClient
from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings
from fruitmap.rpc.retry import RetryPolicy, RetryStats, call_with_retries
from fruitmap.rpc.status import to_rpc_status


class _FakeRpcError(grpc.RpcError):
    """A failed call as the client sees it, with the status a server would send."""

    def __init__(self, error: errors.FruitmapError | None, code=grpc.StatusCode.UNAVAILABLE):
        self._status = to_rpc_status(error) if error is not None else None
        self._code = self._status.code if self._status is not None else code

    def code(self):
        return self._code

    def details(self):
        return self._status.details if self._status is not None else "connection refused"

    def trailing_metadata(self):
        return self._status.trailing_metadata if self._status is not None else ()


def _busy(retry_after_s: float = 0.5) -> _FakeRpcError:
    return _FakeRpcError(
        errors.ResourceExhaustedError("busy", retry_after_s=retry_after_s, reason="WORKER_BUSY")
    )


class _Clock:
    """Virtual time: `sleep` advances it, so waits are exact and tests take no time."""

    def __init__(self):
        self.now = 0.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


def _to_error(rpc_error) -> errors.FruitmapError:
    from fruitmap.clients.completer_client import domain_error

    return domain_error(rpc_error)


def _run(answers, policy: RetryPolicy, clock: _Clock, stats: RetryStats | None = None):
    """call_with_retries over a scripted list of answers (an exception or a value each)."""
    answers = list(answers)
    timeouts = []

    def attempt(timeout_s):
        timeouts.append(timeout_s)
        answer = answers.pop(0)
        if isinstance(answer, Exception):
            raise answer
        return answer

    result = call_with_retries(attempt, policy, _to_error, stats, clock=clock, sleep=clock.sleep)
    return result, timeouts


def test_a_wait_is_never_shorter_than_the_hint_and_spreads_above_it():
    policy = RetryPolicy(rng=random.Random(1))
    waits = [policy.wait_s(0, 0.5) for _ in range(200)]
    assert min(waits) >= 0.5
    assert max(waits) <= 0.75  # hint + at most half of it
    assert len({round(w, 4) for w in waits}) > 150  # refused together, back at different times


def test_without_a_hint_the_back_off_grows_up_to_its_cap():
    policy = RetryPolicy(base_s=0.1, cap_s=2.0, rng=random.Random(2))
    for retry in range(8):
        bound = min(2.0, 0.1 * 2**retry)
        assert all(0.0 <= policy.wait_s(retry, None) <= bound for _ in range(50))


def test_busy_answers_are_retried_until_the_worker_takes_the_call():
    clock, stats = _Clock(), RetryStats()
    result, timeouts = _run([_busy(), _busy(), _busy(), "done"], RetryPolicy(), clock, stats)
    assert result == "done" and stats.retries_busy == 3
    assert all(s >= 0.5 for s in clock.sleeps)  # the server's hint is a floor
    # Each attempt may use what is left of the budget, no more.
    assert timeouts[0] == pytest.approx(120.0)
    assert timeouts[-1] == pytest.approx(120.0 - sum(clock.sleeps))


def test_the_budget_bounds_the_whole_call_not_the_number_of_attempts():
    clock = _Clock()
    policy = RetryPolicy(budget_s=10.0)
    with pytest.raises(errors.ResourceExhaustedError) as caught:
        _run([_busy(1.0)] * 1000, policy, clock)
    assert caught.value.reason == "WORKER_BUSY"
    assert clock.now <= 10.0  # never slept past the deadline
    assert len(clock.sleeps) >= 4  # and kept trying while there was time


def test_no_worker_answering_fails_fast_with_unavailable():
    clock = _Clock()
    policy = RetryPolicy(budget_s=120.0, connect_window_s=3.0)
    with pytest.raises(errors.UnavailableError) as caught:
        _run([_FakeRpcError(None)] * 1000, policy, clock)
    assert caught.value.reason == "NO_WORKER_REACHABLE"
    assert clock.now == pytest.approx(3.0)  # the window, not the 120 s budget


def test_a_busy_answer_restarts_the_connect_window():
    """A worker that answers "busy" is reachable: only unanswered time counts."""
    clock = _Clock()
    policy = RetryPolicy(connect_window_s=3.0, rng=random.Random(3))
    # The busy wait alone (>= 3.5 s) outlasts the window: only a restart lets the call go on.
    answers = [_FakeRpcError(None)] * 3 + [_busy(3.5)] + [_FakeRpcError(None)] * 3 + ["done"]
    result, _ = _run(answers, policy, clock)
    assert result == "done"


def test_other_failures_are_not_retried():
    clock = _Clock()
    invalid = _FakeRpcError(errors.InvalidArgumentError("bad species", reason="UNKNOWN_SPECIES"))
    with pytest.raises(errors.InvalidArgumentError):
        _run([invalid, "never"], RetryPolicy(), clock)
    assert clock.sleeps == []


def test_a_dead_worker_is_unavailable_within_the_connect_window():
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    client = CompleterClient(f"127.0.0.1:{port}", timeout_s=300.0, connect_window_s=1.0)
    with client, pytest.raises(errors.UnavailableError) as caught:
        client.server_info()
    assert caught.value.reason == "NO_WORKER_REACHABLE"  # not DEADLINE_EXCEEDED after 300 s


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    return train_tiny_prior(tmp_path_factory.mktemp("prior") / "strawberry.pt")


def _workers(prior, count: int):
    servers = []
    for _ in range(count):
        settings = CompleterSettings(host="127.0.0.1", port=0, max_concurrent_requests=1)
        server, _ = build_completer_server(settings, PriorStore({SPECIES: prior}))
        servers.append(server)
    return servers


@pytest.mark.parametrize("workers", [1, 2])
def test_forty_concurrent_requests_all_complete(prior, workers):
    """More requests than slots: every one is served, only later (one slot per worker)."""
    servers = _workers(prior, workers)
    try:
        targets = [f"127.0.0.1:{server.port}" for server in servers]
        with CompleterClient(targets) as client:
            inp = sphere_input()
            start = threading.Barrier(40)

            def complete(_):
                start.wait()
                return client.complete(inp)

            with ThreadPoolExecutor(40) as pool:
                results = list(pool.map(complete, range(40)))
        assert len(results) == 40 and all(len(r.faces) > 0 for r in results)
        assert client.retry_stats.retries_busy > 0  # the load did exceed the slots
    finally:
        for server in servers:
            server.stop(0)
