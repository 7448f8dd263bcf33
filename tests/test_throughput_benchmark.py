"""`fruitmap bench throughput`: one tiny real run, its burner's end, and its option checks."""

from __future__ import annotations

import dataclasses
import json
import os

import pytest

from fruitmap.cli.main import main
from fruitmap.errors import InvalidArgumentError
from fruitmap.evaluation import throughput_benchmark
from fruitmap.evaluation.cpu_burner import CpuBurner
from fruitmap.evaluation.throughput_benchmark import (
    ThroughputBenchmark,
    ThroughputConfig,
    WorkerConfig,
    parse_configs,
    parse_loads,
)

TINY = ThroughputConfig(
    configs=(WorkerConfig(1, 1, 1),), loads=("quiet", "contended"), requests=2, distinct_cases=1
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _recording_burners(patch) -> list[CpuBurner]:
    """Every CpuBurner the benchmark enters, appended to the returned list."""
    burners: list[CpuBurner] = []
    enter = CpuBurner.__enter__

    def recording_enter(self):
        burners.append(self)
        return enter(self)

    patch.setattr(CpuBurner, "__enter__", recording_enter)
    return burners


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """(report, the burners it ran, throughput.json, throughput.md) of one 1x1x1 run, each
    load: starting a worker takes seconds, so the assertions share it."""
    with pytest.MonkeyPatch.context() as patch:
        burners = _recording_burners(patch)
        report = ThroughputBenchmark(TINY).run()
    json_path, markdown_path = report.write(tmp_path_factory.mktemp("throughput"))
    return report, burners, json_path, markdown_path


def test_every_request_completes_and_only_the_contended_run_has_a_burner(tiny):
    report, burners, _, _ = tiny
    quiet, contended = report.runs
    assert (quiet.load, contended.load) == ("quiet", "contended")
    for run in report.runs:
        assert run.completed == run.requests == 2, run.failures_by_reason
        assert run.failures_by_reason == {} and run.warm_up_failures_by_reason == {}
        assert run.completions_per_s > 0 and run.completions_per_s_per_core > 0
        assert len(run.latencies_s) == 2 and run.p90_latency_s >= run.median_latency_s > 0
        assert len(run.loadavg_before) == 3
    assert quiet.burner_iterations_per_s is None and quiet.burner_processes == 0
    assert contended.burner_iterations_per_s > 0 and contended.burner_processes == 1
    assert len(burners) == 1 and not any(_alive(pid) for pid in burners[0].pids)


def test_the_json_and_the_table_have_a_row_per_configuration_and_load(tiny):
    _, _, json_path, markdown_path = tiny
    document = json.loads(json_path.read_text())
    assert document["command"].startswith("fruitmap bench throughput --configs 1x1x1 ")
    assert {"machine", "date", "git_commit", "cores"} <= set(document)
    assert document["config"]["configs"] == ["1x1x1"]
    rows = document["runs"]
    assert [(row["config"], row["load"]) for row in rows] == [
        ("1x1x1", "quiet"),
        ("1x1x1", "contended"),
    ]
    assert rows[0]["burner_iterations_per_s"] is None and rows[1]["burner_iterations_per_s"] > 0
    assert all(row["completed"] == 2 and row["completions_per_s"] > 0 for row in rows)
    table = markdown_path.read_text()
    assert "| workers | slots | threads | load | completions/s (range) |" in table
    assert [
        line.split("|")[4].strip() for line in table.splitlines() if line.startswith("| 1 ")
    ] == [
        "quiet",
        "contended",
    ]
    assert "fruitmap bench throughput --configs 1x1x1" in table


def test_the_burner_ends_when_its_block_raises():
    with pytest.raises(RuntimeError), CpuBurner(2) as burner:
        pids = burner.pids
        assert len(pids) == 2 and all(_alive(pid) for pid in pids)
        raise RuntimeError("mid-run")
    assert not any(_alive(pid) for pid in pids)
    assert burner.iterations_per_s > 0  # it still reports what it did


class _NoServer:
    """A LocalServer that starts nothing: the run below fails before any request is sent."""

    def __init__(self, *_args, **_kwargs):
        self.address = "127.0.0.1:9"

    def start(self, wait: bool = True):
        return self

    def wait_serving(self) -> None:
        pass

    def stop(self, timeout_s: float = 30.0) -> None:
        pass


def test_the_burner_is_gone_when_the_run_raises_mid_batch(monkeypatch):
    burners = _recording_burners(monkeypatch)

    def batch(client, inputs, requests, in_flight):
        if not burners:
            return [(0.1, None)] * requests, 0.1  # the warm-up, before the burner
        assert all(_alive(pid) for pid in burners[0].pids)  # it runs beside the timed batch
        raise RuntimeError("mid-run")

    monkeypatch.setattr(throughput_benchmark, "LocalServer", _NoServer)
    monkeypatch.setattr(throughput_benchmark, "send_batch", batch)
    config = dataclasses.replace(TINY, loads=("contended",), requests=1)
    with pytest.raises(RuntimeError, match="mid-run"):
        ThroughputBenchmark(config).run()
    assert len(burners) == 1 and not any(_alive(pid) for pid in burners[0].pids)


BAD_OPTIONS = {
    "2x": (lambda: WorkerConfig.parse("2x"), "WORKERSxSLOTSxTHREADS"),
    "2x1": (lambda: WorkerConfig.parse("2x1"), "WORKERSxSLOTSxTHREADS"),
    "2x1x1x1": (lambda: WorkerConfig.parse("2x1x1x1"), "WORKERSxSLOTSxTHREADS"),
    "ax1x1": (lambda: WorkerConfig.parse("ax1x1"), "WORKERSxSLOTSxTHREADS"),
    "-1x1x1": (lambda: WorkerConfig.parse("-1x1x1"), "WORKERSxSLOTSxTHREADS"),
    "0 workers": (lambda: WorkerConfig.parse("0x1x1"), ">= 1"),
    "0 slots": (lambda: WorkerConfig.parse("1x0x1"), ">= 1"),
    "0 threads": (lambda: WorkerConfig.parse("1x1x0"), ">= 1"),
    "no configs": (lambda: parse_configs(","), "WORKERSxSLOTSxTHREADS"),
    "one bad config": (lambda: parse_configs("1x1x1,2x"), "WORKERSxSLOTSxTHREADS"),
    "unknown load": (lambda: parse_loads("busy"), "quiet, contended"),
    "one unknown load": (lambda: parse_loads("quiet,busy"), "quiet, contended"),
    "no loads": (lambda: parse_loads(""), "quiet, contended"),
    "0 requests": (lambda: ThroughputConfig(requests=0).check(), ">= 1"),
    "0 distinct cases": (lambda: ThroughputConfig(distinct_cases=0).check(), ">= 1"),
    "0 burner processes": (lambda: ThroughputConfig(burner_processes=0).check(), ">= 1"),
    "empty configs": (lambda: ThroughputConfig(configs=()).check(), "WORKERSxSLOTSxTHREADS"),
    "built with 0 threads": (
        lambda: ThroughputConfig(configs=(WorkerConfig(1, 1, 0),)).check(),
        ">= 1",
    ),
    "empty loads": (lambda: ThroughputConfig(loads=()).check(), "quiet, contended"),
    "built with a bad load": (
        lambda: ThroughputConfig(loads=("noisy",)).check(),
        "quiet, contended",
    ),
    "benchmark of 0 requests": (lambda: ThroughputBenchmark(ThroughputConfig(requests=0)), ">= 1"),
}


@pytest.mark.parametrize("case", BAD_OPTIONS)
def test_bad_options_are_bad_arg_and_say_what_is_allowed(case):
    bad, allowed = BAD_OPTIONS[case]
    with pytest.raises(InvalidArgumentError) as error:
        bad()
    assert error.value.reason == "BAD_ARG" and allowed in error.value.message


@pytest.mark.parametrize("option", [["--configs", "2x"], ["--loads", "busy"], ["--requests", "0"]])
def test_the_cli_refuses_bad_options_with_a_message(option, tmp_path, capsys):
    assert main(["bench", "throughput", *option, "--out", str(tmp_path)]) != 0
    err = capsys.readouterr().err
    assert "[BAD_ARG]" in err and option[1] in err
    assert not any(tmp_path.iterdir())  # refused before anything ran


def _run(repeat: int, wall_s: float, latencies: list[float], load: str = "quiet"):
    return throughput_benchmark.ThroughputRun(
        workers=2, slots=1, threads=1, load=load, requests=len(latencies),
        completed=len(latencies), failures_by_reason={}, wall_s=wall_s, latencies_s=latencies,
        retries_busy=1, retries_unavailable=0, cores=2, loadavg_before=(0.0, 0.0, 0.0),
        warm_up_failures_by_reason={}, repeat=repeat,
    )  # fmt: skip


def test_repeats_make_one_row_with_the_median_rate_and_its_range():
    runs = [_run(0, 4.0, [1.0] * 4), _run(1, 2.0, [0.5] * 4), _run(2, 8.0, [2.0] * 4)]
    rows = throughput_benchmark.markdown_table(runs).splitlines()[2:]
    assert len(rows) == 1
    cells = [cell.strip() for cell in rows[0].strip("|").split("|")]
    assert cells[4] == "1.000 (0.500-2.000)"  # completions/s: median of 1, 2 and 0.5
    assert cells[5] == "0.500"  # per core
    assert cells[6] == "1.00" and cells[8] == "3"  # latency over all requests; retries summed


def test_repeats_below_one_are_refused():
    with pytest.raises(InvalidArgumentError) as error:
        ThroughputConfig(repeats=0).check()
    assert error.value.reason == "BAD_ARG" and "--repeats" in str(error.value)
