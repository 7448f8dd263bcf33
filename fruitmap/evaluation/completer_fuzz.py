"""Fuzz drill of a completer worker: thousands of malformed requests, then is it still well?

`fuzz_worker` sends `requests` malformed CompleteRequests (fruitmap.evaluation
.malformed_requests: seven kinds, from one valid request) as raw bytes, from `clients` threads
at once, to one `fruitmap serve completer` process (fruitmap.rpc.local_server), each with a
deadline of `timeout_s`. It counts the status codes (overall, per kind) and the ErrorInfo
reasons, the lines and bytes the worker logged meanwhile, and checks afterwards that the process
runs, says SERVING and completes the valid request. INTERNAL or UNKNOWN would be a server fault;
DEADLINE_EXCEEDED (a request that passed validation but asked for long work) and
RESOURCE_EXHAUSTED (busy) are the client's outcomes. `completer_fuzz` is the CLI's drill
(`fruitmap drill completer-fuzz`): the same against a worker with the shipped priors.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc

from fruitmap.evaluation.malformed_requests import request_for
from fruitmap.rpc.local_server import LocalServer
from fruitmap.rpc.status import error_info_from
from fruitmap.v1 import completer_pb2, completer_pb2_grpc

COMPLETE_METHOD = "/fruitmap.v1.CompleterService/Complete"
SERVER_FAULTS = ("INTERNAL", "UNKNOWN")


def fuzz_worker(
    server: LocalServer,
    valid: completer_pb2.CompleteRequest,
    *,
    requests: int = 3000,
    seed: int = 0,
    clients: int = 8,
    timeout_s: float = 5.0,
) -> dict:
    """Runs the drill against the started `server` (see the module doc); the counts."""
    codes: Counter = Counter()
    by_kind: dict[str, Counter] = {}
    reasons: Counter = Counter()
    lock = threading.Lock()
    log_before = server.log_text
    with grpc.insecure_channel(server.address) as channel:
        # Identity serialisers: the bytes go out as they are, protobuf or not.
        call = channel.unary_unary(
            COMPLETE_METHOD, request_serializer=None, response_deserializer=None
        )

        def one(index: int) -> None:
            kind, payload = request_for(seed, index, valid)
            reason = ""
            try:
                call(payload, timeout=timeout_s)
                code = "OK"
            except grpc.RpcError as error:
                code = error.code().name
                info = error_info_from(error)
                reason = info.reason if info is not None else ""
            with lock:
                codes[code] += 1
                by_kind.setdefault(kind, Counter())[code] += 1
                if reason:
                    reasons[reason] += 1

        started = time.perf_counter()
        with ThreadPoolExecutor(clients) as pool:
            list(pool.map(one, range(requests)))
        wall_s = time.perf_counter() - started
        health = health_pb2_grpc.HealthStub(channel).Check(
            health_pb2.HealthCheckRequest(), timeout=10
        )
        valid_completes = _completes(channel, valid)
    drill_log = server.log_text[len(log_before) :]
    return {
        "requests": requests,
        "clients": clients,
        "timeout_s": timeout_s,
        "seed": seed,
        "wall_s": round(wall_s, 1),
        "codes": dict(codes.most_common()),
        "server_faults": sum(codes[code] for code in SERVER_FAULTS),
        "codes_by_kind": {kind: dict(counts) for kind, counts in sorted(by_kind.items())},
        "reasons": dict(reasons.most_common()),
        "log_lines": drill_log.count("\n"),
        "log_bytes": len(drill_log.encode()),
        "process_running": server.running,
        "health_after": health_pb2.HealthCheckResponse.ServingStatus.Name(health.status),
        "valid_request_completes": valid_completes,
    }


def _completes(channel, request: completer_pb2.CompleteRequest) -> bool:
    try:
        completer_pb2_grpc.CompleterServiceStub(channel).Complete(request, timeout=120)
        return True
    except grpc.RpcError:
        return False


def completer_fuzz(
    *, requests: int = 3000, seed: int = 0, clients: int = 8, timeout_s: float = 5.0
) -> dict:
    """The drill against a `fruitmap serve completer` with the shipped priors, one slot per
    client (a busy worker would answer before validating); the valid request is the first of
    the benchmark's partial sweet peppers, at 3 LM iterations."""
    from fruitmap.completer.request_codec import request_from_input
    from fruitmap.evaluation.harness import wire_cases

    inp = wire_cases("sweet_pepper", 1)[0].inp
    inp.params = inp.params.model_copy(update={"max_iterations": 3})
    valid = request_from_input(inp, request_id="fuzz-drill")
    env = {
        "FRUITMAP_COMPLETER_MAX_CONCURRENT_REQUESTS": str(clients),
        "FRUITMAP_COMPLETER_TORCH_THREADS": "1",
    }
    with LocalServer("completer", env=env) as server:
        return fuzz_worker(
            server, valid, requests=requests, seed=seed, clients=clients, timeout_s=timeout_s
        )
