"""CompleterService: translates fruitmap.v1 messages to the completion domain and back.

No algorithm here: requests are validated and converted (fruitmap.completer.request_codec),
the work is fruitmap.completer.pipeline.complete, and errors become statuses in one place
(fruitmap.rpc.status).
"""

from __future__ import annotations

import contextvars
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import fruitmap
from fruitmap.completer.metrics import CompleterMetrics
from fruitmap.completer.worker_slots import WorkerSlots
from fruitmap.errors import CancelledError, DeadlineExceededError, ResourceExhaustedError
from fruitmap.rpc.status import translate_errors
from fruitmap.v1 import common_pb2, completer_pb2, completer_pb2_grpc

_log = logging.getLogger(__name__)


class CompleterServicer(completer_pb2_grpc.CompleterServiceServicer):
    """Serves completions with the priors in `prior_store`, at most `max_concurrent` at once."""

    def __init__(
        self,
        prior_store,
        *,
        max_concurrent: int = 1,
        device: str = "cpu",
        torch_threads: int = 1,
        max_request_s: float | None = None,
        metrics: CompleterMetrics | None = None,
    ):
        self.prior_store = prior_store
        self.max_concurrent = max_concurrent
        self.device = device
        self.torch_threads = torch_threads
        self.max_request_s = max_request_s
        self._slots = WorkerSlots(max_concurrent)
        self.metrics = metrics or CompleterMetrics()
        self.metrics.watch_slots(self._slots)
        # Every completion (and the whole warm-up) runs on these threads, never on gRPC's
        # handler threads or the main thread: after one torch parallel op on the main thread,
        # completions on another thread took twice as long (decision 020;
        # presumably a second OpenMP thread team). The warm-up warms the threads that serve.
        self._completion_threads = ThreadPoolExecutor(
            max_workers=max_concurrent, thread_name_prefix="completion"
        )

    @property
    def active_requests(self) -> int:
        return self._slots.active

    @translate_errors
    def ListPriors(self, request, context):
        priors = [
            common_pb2.PriorInfo(
                species=prior.species,
                architecture=str(prior.architecture),
                latent_size=prior.latent_size,
                clamp_distance_m=prior.clamp_distance_m,
                radius_bound_m=prior.radius_bound_m,
                training_shapes=int(prior.training.get("shapes", 0)),
                training_set=str(prior.training.get("source", "")),
                format_version=prior.format_version,
                species_definition_json=_definition_json(prior),
            )
            for prior in self.prior_store.all()
        ]
        return completer_pb2.ListPriorsResponse(priors=priors)

    @translate_errors
    def GetServerInfo(self, request, context):
        return completer_pb2.GetServerInfoResponse(
            package_version=fruitmap.__version__,
            api_version=fruitmap.API_VERSION,
            max_concurrent_requests=self.max_concurrent,
            active_requests=self.active_requests,
            device=self.device,
            torch_threads=self.torch_threads,
        )

    @translate_errors
    def Complete(self, request, context):
        from fruitmap.completer.pipeline import complete
        from fruitmap.completer.request_codec import input_from_request, response_from_result

        token = self._acquire_slot(request.request_id, _replicas(context))
        completed = False
        try:
            stop_check = stop_check_for(context, self.max_request_s)
            inp = input_from_request(request)
            prior = self.prior_store.get(inp.species)
            stop_check()  # the deadline may have passed while the request was decoded
            result = self.run_completion(complete, inp, prior, stop_check=stop_check)
            completed = True
            self.metrics.observe_timings(result.timings)
            return response_from_result(
                result, request_id=request.request_id, include_ply=request.include_ply
            )
        except ResourceExhaustedError as error:
            if error.reason == "WORK_BUDGET_EXCEEDED":
                self.metrics.budget_exceeded.inc()
            raise
        finally:
            self._release_slot(token, completed)

    def run_completion(self, complete_fn, *args, **kwargs):
        """Runs `complete_fn` on a completion thread and waits for it (errors propagate)."""
        kwargs.setdefault("device", self.device)
        # In a copy of the caller's context: the completion's log lines name its request id.
        run = contextvars.copy_context().run
        return self._completion_threads.submit(run, complete_fn, *args, **kwargs).result()

    def _acquire_slot(self, request_id: str = "", replicas: int = 1) -> int:
        """Takes a slot without waiting, or raises WORKER_BUSY with a retry hint that counts
        the callers already waiting (worker_slots.py)."""
        try:
            return self._slots.acquire(request_id, replicas)
        except ResourceExhaustedError:
            self.metrics.rejected_busy.inc()
            raise

    def _release_slot(self, token: int, completed: bool = False) -> None:
        self._slots.release(token, completed)


def _definition_json(prior) -> str:
    """The species definition the prior completes with, as JSON ("" when it has none)."""
    from fruitmap.errors import NotFoundError
    from fruitmap.priors.prior import definition_of

    try:
        return definition_of(prior).to_json()
    except NotFoundError:  # an older prior file of a species fruitmap does not ship
        return ""


REPLICAS_METADATA = "fruitmap-replicas"


def _replicas(context) -> int:
    """The number of workers the caller balances over (request metadata; 1 when absent)."""
    for key, value in context.invocation_metadata() or ():
        if key == REPLICAS_METADATA:
            try:
                return min(max(int(value), 1), 1000)
            except ValueError:
                return 1
    return 1


def stop_check_for(context, budget_s: float | None = None) -> Callable[[], None]:
    """A StopCheck for the LM loop: raises once the call is cancelled, past its deadline, or
    past the worker's work budget `budget_s` (from the call's start).

    Cancellation is cooperative (gRPC examples): the RPC's termination callback sets an event
    that the loop polls between iterations; the deadline is read from `time_remaining()`.
    """
    terminated = threading.Event()
    if not context.add_callback(terminated.set):
        terminated.set()  # the call had already ended
    started = time.monotonic()

    def stop_check() -> None:
        remaining_s = context.time_remaining()
        if remaining_s is not None and remaining_s <= 0:
            raise DeadlineExceededError("the call's deadline passed during the completion")
        if terminated.is_set() or not context.is_active():
            raise CancelledError("the client cancelled the call")
        if budget_s is not None and time.monotonic() - started > budget_s:
            # No RetryInfo: the same request would exceed the budget again.
            raise ResourceExhaustedError(
                f"the completion used the worker's work budget of {budget_s:g} s; ask for "
                "less work (rotation_hypotheses, restart_rotations, max_iterations, "
                "spread_below_coverage) or "
                "use a worker with a larger --max-request-s",
                reason="WORK_BUDGET_EXCEEDED",
                metadata={"max_request_s": f"{budget_s:g}"},
            )

    return stop_check
