"""Fault drills of the mapper service, run against real servers in their own processes.

- `mapper_kills`: the mapper is SIGKILLed at random moments of a stream and restarted each
  time; the robot's client resumes from what the mapper reports; the session must end with the
  fruit set (ids and every detection each integrated) of an uninterrupted run, every fruit
  completed.
- `completer_kills`: one of two completer workers is SIGKILLed while it completes, again and
  again, and restarted; every fruit must end completed.
- `workers_down`: every completer worker is stopped for a while mid-row and started again;
  ingest must not stall (the longest gap between two acknowledgements is reported) and every
  fruit must end completed.
- `malformed_frames`: malformed frames of every kind mixed into a valid stream; each must be
  rejected with a reason and the map of the valid frames must equal a clean run's.
Each returns a dict of counts (docs/operations.md keeps the current table).
"""

from __future__ import annotations

import io
import json
import random
import tempfile
import threading
import time
import zipfile
from pathlib import Path

from fruitmap.rpc.local_server import LocalServer


def _session(client, dataset, session_id: str, map_params: dict | None = None):
    from fruitmap.rpc.arrays import intrinsics_to_proto
    from fruitmap.sequence import Sequence

    camera = Sequence(dataset).camera
    return client.create_session(
        session_id=session_id,
        intrinsics=intrinsics_to_proto(camera.K, camera.width, camera.height),
        depth_scale=camera.depth_scale,
        map_settings=map_params,
    )


def _tracking(client, session_id: str) -> dict:
    archive = zipfile.ZipFile(io.BytesIO(client.export_map(session_id)))
    return json.loads(archive.read("tracking.json"))


def _fruit_statuses(client, session_id: str) -> dict[str, int]:
    """Fruits per status; and per failure message, as "failed: <message>"."""
    from fruitmap.v1 import mapper_pb2

    counts: dict[str, int] = {}
    for fruit in client.list_fruits(session_id):
        name = mapper_pb2.FruitStatus.Name(fruit.status).removeprefix("FRUIT_STATUS_").lower()
        counts[name] = counts.get(name, 0) + 1
        if fruit.status == mapper_pb2.FRUIT_STATUS_FAILED:
            key = f"failed: {fruit.status_message[:160]}"
            counts[key] = counts.get(key, 0) + 1
    return counts


def reference_tracking(dataset) -> dict:
    """tracking.json of an uninterrupted embedded run (no completion: tracking only)."""
    from fruitmap.mapper.pipeline import TRACKING_FILE, run_sequence

    with tempfile.TemporaryDirectory() as out:
        run_sequence(dataset, out)
        return json.loads((Path(out) / TRACKING_FILE).read_text())


def _compare(tracking: dict, reference: dict) -> dict:
    got, want = tracking["fruits"], reference["fruits"]
    lost = sorted(set(want) - set(got), key=int)
    extra = sorted(set(got) - set(want), key=int)
    differing = sorted(
        (k for k in set(got) & set(want) if got[k] != want[k]), key=int
    )  # fmt: skip
    return {
        "reference_fruits": len(want),
        "fruits": len(got),
        "lost": len(lost),
        "duplicated_or_extra": len(extra),
        "fruits_with_other_detections": len(differing),
    }


def mapper_kills(dataset, *, kills: int = 10, seed: int = 0, checkpoint_every: int = 50) -> dict:
    from fruitmap.clients.mapper_client import MapperClient, sequence_frames
    from fruitmap.sequence import Sequence

    frames = len(Sequence(dataset))
    rng = random.Random(seed)
    # Kill moments: after this many acknowledgements of the current server (spread over the row).
    moments = sorted(rng.sample(range(5, frames - 5), kills))
    with tempfile.TemporaryDirectory() as data:
        server = LocalServer(
            "mapper", ["--data-dir", data, "--checkpoint-every", str(checkpoint_every)]
        ).start()
        killed = []
        acks = {"count": 0}
        trigger = threading.Event()

        def on_ack(response):
            acks["count"] += 1
            if moments and response.frame_index >= moments[0]:
                moments.pop(0)
                trigger.set()

        def killer():
            while True:
                trigger.wait()
                trigger.clear()
                if stop.is_set():
                    return
                server.kill()
                killed.append(time.monotonic())
                server.start()

        stop = threading.Event()
        thread = threading.Thread(target=killer, daemon=True)
        thread.start()
        try:
            with MapperClient(server.address) as client:
                _session(client, dataset, "drill")
                summary = client.stream_frames(
                    "drill",
                    sequence_frames(dataset, requests=True),
                    on_ack=on_ack,
                    max_reconnects=10 * kills,
                )
                stop.set()
                trigger.set()
                thread.join()
                client.close_session("drill", wait_for_completion=True, timeout_s=1800)
                tracking = _tracking(client, "drill")
                statuses = _fruit_statuses(client, "drill")
        finally:
            stop.set()
            trigger.set()
            server.stop()
    return {
        "frames": frames,
        "kills": len(killed),
        "reconnects": summary.reconnects,
        "acknowledgements": acks["count"],
        "statuses": statuses,
        **_compare(tracking, reference_tracking(dataset)),
    }


class _Activity:
    """How many completions a worker is running (GetServerInfo), over one kept channel."""

    def __init__(self, address: str):
        self.address = address
        self._client = None

    def active(self) -> int:
        from fruitmap.clients.completer_client import CompleterClient

        try:
            if self._client is None:
                self._client = CompleterClient(self.address, timeout_s=0.5, max_attempts=1)
            return self._client.server_info().active_requests
        except Exception:  # down or restarting: nothing to kill
            if self._client is not None:
                self._client.close()
            self._client = None
            return 0


def _wait_closed(client, session_id: str, timeout_s: float) -> None:
    from fruitmap.v1 import mapper_pb2

    deadline = time.monotonic() + timeout_s
    while client.get_session(session_id).state != mapper_pb2.SESSION_STATE_CLOSED:
        if time.monotonic() > deadline:
            raise TimeoutError(f"session {session_id} not done after {timeout_s:.0f} s")
        time.sleep(0.2)


def completer_kills(dataset, *, kills: int = 10, restart_after_s: float = 1.0) -> dict:
    """Two workers behind a mapper server; one of them is killed while it completes a fruit,
    `kills` times (as long as fruits remain), and restarted."""
    from fruitmap.clients.mapper_client import MapperClient, sequence_frames

    workers = [LocalServer("completer").start() for _ in range(2)]
    mapper = LocalServer("mapper", [a for w in workers for a in ("--completer", w.address)]).start()
    killed: list[str] = []
    restarts: list[threading.Timer] = []
    done = threading.Event()
    activity = [_Activity(w.address) for w in workers]

    def killer():
        turn = 0
        while not done.is_set() and len(killed) < kills:
            for i in (turn % 2, (turn + 1) % 2):  # the other one first, if both are busy
                if workers[i].running and activity[i].active() > 0:
                    workers[i].kill()
                    killed.append(workers[i].address)
                    restart = threading.Timer(restart_after_s, workers[i].start)
                    restart.start()
                    restarts.append(restart)
                    turn = i + 1
                    break
            time.sleep(0.01)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    try:
        with MapperClient(mapper.address) as client:
            _session(client, dataset, "drill")
            client.stream_frames("drill", sequence_frames(dataset, requests=True))
            client.close_session("drill", wait_for_completion=False)
            _wait_closed(client, "drill", 1800)
            done.set()
            thread.join()
            statuses = _fruit_statuses(client, "drill")
    finally:
        done.set()
        for restart in restarts:
            restart.join()  # no worker may start after it was stopped below
        mapper.stop()
        for worker in workers:
            worker.stop()
    return {"kills": len(killed), "statuses": statuses, "fruits": sum(statuses.values())}


def workers_down(dataset, *, down_s: float = 30.0, at_fraction: float = 0.3) -> dict:
    """Every worker stopped for `down_s` from `at_fraction` of the row on."""
    from fruitmap.clients.mapper_client import MapperClient, sequence_frames
    from fruitmap.sequence import Sequence

    frames = len(Sequence(dataset))
    workers = [LocalServer("completer").start() for _ in range(2)]
    mapper = LocalServer("mapper", [a for w in workers for a in ("--completer", w.address)]).start()
    gaps, last = [], [None]
    state = {"down_at": None, "up_at": None, "gap_frames": [], "while_down": 0}

    def on_ack(response):
        now = time.monotonic()
        if state["down_at"] is not None and state["up_at"] is None:
            state["while_down"] += response.status == 1
        if last[0] is not None:  # the first frame's ack includes the session's warm-up
            gaps.append(now - last[0])
            state["gap_frames"].append(response.frame_index)
        last[0] = now
        if state["down_at"] is None and response.frame_index >= at_fraction * frames:
            state["down_at"] = now
            threading.Thread(target=take_down).start()

    def take_down():
        for worker in workers:
            worker.kill()
        threading.Timer(down_s, restart).start()

    def restart():
        for worker in workers:
            worker.start()
        state["up_at"] = time.monotonic()

    try:
        with MapperClient(mapper.address) as client:
            _session(client, dataset, "drill")
            start = time.monotonic()
            client.stream_frames("drill", sequence_frames(dataset, requests=True), on_ack=on_ack)
            ingest_s = time.monotonic() - start
            while state["up_at"] is None:
                time.sleep(0.2)
            client.close_session("drill", wait_for_completion=True, timeout_s=1800)
            done_s = time.monotonic() - state["up_at"]
            statuses = _fruit_statuses(client, "drill")
    finally:
        mapper.stop()
        for worker in workers:
            worker.stop()
    return {
        "frames": frames,
        "down_s": down_s,
        "ingest_fps": frames / ingest_s,
        "longest_ack_gap_s": max(gaps),
        "longest_gap_at_frame": state["gap_frames"][gaps.index(max(gaps))],
        "workers_down_at_frame": int(at_fraction * frames),
        "frames_integrated_while_down": state["while_down"],
        "median_ack_gap_s": sorted(gaps)[len(gaps) // 2],
        "all_completed_s_after_workers_back": done_s,
        "statuses": statuses,
    }


def malformed_frames(dataset, *, count: int = 1000, seed: int = 0) -> dict:
    """`count` malformed frames in a valid stream (fruitmap.evaluation.frame_corruptions)."""
    from fruitmap.clients.mapper_client import MapperClient, sequence_frames
    from fruitmap.evaluation.frame_corruptions import corrupted_stream

    mapper = LocalServer("mapper").start()
    try:
        with MapperClient(mapper.address) as client:
            for session_id in ("clean", "mixed"):
                _session(client, dataset, session_id)
            client.stream_frames("clean", sequence_frames(dataset, requests=True))
            valid = list(sequence_frames(dataset)(None))
            stream, kinds = corrupted_stream(valid, count, seed)
            acks = []
            client.stream_frames("mixed", lambda after: iter(stream), on_ack=acks.append)
            for session_id in ("clean", "mixed"):
                client.close_session(session_id, wait_for_completion=False)
            clean, mixed = _tracking(client, "clean"), _tracking(client, "mixed")
    finally:
        mapper.stop()
    rejected = [a for a in acks if a.status == 2]
    reasons: dict[str, int] = {}
    for ack in rejected:
        reasons[ack.reason] = reasons.get(ack.reason, 0) + 1
    return {
        "valid_frames": len(valid),
        "malformed_frames": count,
        "kinds": len(set(kinds)),
        "rejected": len(rejected),
        "rejected_with_reason": sum(bool(a.reason and a.message) for a in rejected),
        "malformed_integrated": count - len(rejected),
        "reasons": dict(sorted(reasons.items())),
        "map_equals_clean_run": mixed == clean,
        **_compare(mixed, clean),
    }
