"""Builds and runs a completer server: load priors, then SERVING."""

from __future__ import annotations

import logging

from fruitmap.completer.metrics import CompleterMetrics
from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.servicer import CompleterServicer
from fruitmap.completer.warm_up import warm_up
from fruitmap.config import CompleterSettings
from fruitmap.rpc.server import FruitmapServer, MiB, ServerOptions
from fruitmap.rpc.server_security import security_options
from fruitmap.v1 import completer_pb2, completer_pb2_grpc

_log = logging.getLogger(__name__)

SERVICE_NAME = completer_pb2.DESCRIPTOR.services_by_name["CompleterService"].full_name


def build_completer_server(
    settings: CompleterSettings, prior_store: PriorStore | None = None
) -> tuple[FruitmapServer, CompleterServicer]:
    """A started server that answers health SERVING once its priors are loaded."""
    import torch

    torch.set_num_threads(settings.torch_threads)
    options = ServerOptions(
        host=settings.host,
        port=settings.port,
        max_message_bytes=int(settings.max_message_mib * MiB),
        max_workers=max(settings.max_workers, settings.max_concurrent_requests + 2),
        grace_s=settings.grace_s,
        drain_s=settings.drain_s,
        **security_options(settings),
        metrics_port=settings.metrics_port or None,  # 0: no endpoint
        metrics_host=settings.metrics_host or None,
    )
    metrics = CompleterMetrics()
    servicer_box = {}

    def add(server):
        servicer = CompleterServicer(
            prior_store or PriorStore({}),
            max_concurrent=settings.max_concurrent_requests,
            device=settings.device,
            torch_threads=settings.torch_threads,
            max_request_s=settings.max_request_s,
            metrics=metrics,
        )
        servicer_box["servicer"] = servicer
        completer_pb2_grpc.add_CompleterServiceServicer_to_server(servicer, server)

    server = FruitmapServer(options, add, [SERVICE_NAME], metrics.registry).start()
    servicer = servicer_box["servicer"]
    if prior_store is None:
        # Health stays NOT_SERVING while the priors load, so no request arrives before them.
        servicer.prior_store = PriorStore.load(
            settings.prior_files, device=settings.device, priors_dir=settings.priors_dir
        )
        warm_up(servicer.prior_store, run=servicer.run_completion, device=settings.device)
    server.set_serving()
    return server, servicer


def serve(settings: CompleterSettings) -> None:
    server, _ = build_completer_server(settings)
    server.run_until_signal()
