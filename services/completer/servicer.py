"""CompleterService: translates fruitmap.v1 messages to the completion domain and back.

No algorithm here: requests are validated and converted (fruitmap.completer.request_codec),
the work is fruitmap.completer.pipeline.complete, and errors become statuses in one place
(fruitmap.rpc.status).
"""

from __future__ import annotations

import logging
import threading

import grpc

import fruitmap
from fruitmap.rpc.status import translate_errors
from fruitmap.v1 import common_pb2, completer_pb2, completer_pb2_grpc

_log = logging.getLogger(__name__)


class CompleterServicer(completer_pb2_grpc.CompleterServiceServicer):
    """Serves completions with the priors in `prior_store`, at most `max_concurrent` at once."""

    def __init__(
        self, prior_store, *, max_concurrent: int = 2, device: str = "cpu", torch_threads: int = 2
    ):
        self.prior_store = prior_store
        self.max_concurrent = max_concurrent
        self.device = device
        self.torch_threads = torch_threads
        self._active = 0
        self._lock = threading.Lock()

    @property
    def active_requests(self) -> int:
        with self._lock:
            return self._active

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

    def Complete(self, request, context):
        # Filled in by the completer issue; until then an honest UNIMPLEMENTED.
        context.abort(grpc.StatusCode.UNIMPLEMENTED, "Complete is not implemented yet")
