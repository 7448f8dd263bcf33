"""Builds and runs a mapper server: sessions restored from the data directory before SERVING."""

from __future__ import annotations

from pathlib import Path

from fruitmap.config import MapperSettings
from fruitmap.mapper.metrics import MapperMetrics
from fruitmap.mapper.servicer import MapperServicer
from fruitmap.mapper.session import RegistrySettings, SessionRegistry
from fruitmap.rpc.server import FruitmapServer, MiB, ServerOptions
from fruitmap.rpc.server_security import security_options
from fruitmap.v1 import mapper_pb2, mapper_pb2_grpc

SERVICE_NAME = mapper_pb2.DESCRIPTOR.services_by_name["MapperService"].full_name


def completer_security(settings: MapperSettings):
    """How the mapper reaches its completer workers: its `completer_*` settings only (not
    FRUITMAP_TOKEN, which holds the tokens the mapper itself accepts)."""
    from fruitmap.rpc.client_security import ClientSecurity

    return ClientSecurity.from_options(
        tls=settings.completer_tls,
        tls_ca=settings.completer_tls_ca,
        tls_client_cert=settings.completer_tls_client_cert,
        tls_client_key=settings.completer_tls_client_key,
        tls_server_name=settings.completer_tls_server_name,
        token_file=settings.completer_token_file,
        allow_insecure_token=settings.completer_allow_insecure_token,
        env={},
    )


def _completer(settings: MapperSettings):
    from fruitmap.mapper.completers import InProcessCompleter, RemoteCompleter

    if settings.completers == ["none"]:
        return None  # map only: frozen fruits stay frozen (ingest benchmarks)
    if settings.completers:
        addresses = settings.completers
        return RemoteCompleter(
            addresses[0] if len(addresses) == 1 else addresses,
            security=completer_security(settings),
        )
    from fruitmap.mapper.species_table import definitions_from_files

    return InProcessCompleter(
        device=settings.device,
        priors_dir=settings.priors_dir,
        definitions=tuple(definitions_from_files(settings.species_definitions)),
    )


def species_of(settings: MapperSettings):
    """The species the mapper's sessions know: the shipped ones, the definitions in the prior
    files of `priors_dir`, then those of the `species_definitions` files (species_table.py)."""
    from fruitmap.mapper.species_table import mapper_species

    return mapper_species(settings.species_definitions, settings.priors_dir)


def build_mapper_server(
    settings: MapperSettings, completer=None, species=None
) -> tuple[FruitmapServer, MapperServicer]:
    """A started mapper server, SERVING once its checkpointed sessions are restored; its
    sessions know `species` (a SpeciesTable; default: species_of(settings))."""
    species = species if species is not None else species_of(settings)  # bad files: no start
    options = ServerOptions(
        host=settings.host,
        port=settings.port,
        max_message_bytes=int(settings.max_message_mib * MiB),
        max_workers=settings.max_workers,
        grace_s=settings.grace_s,
        drain_s=settings.drain_s,
        **security_options(settings),
        metrics_port=settings.metrics_port or None,  # 0: no endpoint
        metrics_host=settings.metrics_host or None,
    )
    completer = completer if completer is not None else _completer(settings)
    registry = SessionRegistry(
        RegistrySettings(
            data_dir=Path(settings.data_dir) if settings.data_dir else None,
            checkpoint_every_frames=settings.checkpoint_every_frames,
            max_sessions=settings.max_sessions,
            completion_workers=settings.completion_workers,
        ),
        completer,
        species,
    )
    metrics = MapperMetrics()
    metrics.watch_sessions(registry, completer)
    servicer = MapperServicer(registry, metrics)
    server = FruitmapServer(
        options,
        lambda s: mapper_pb2_grpc.add_MapperServiceServicer_to_server(servicer, s),
        [SERVICE_NAME],
        metrics.registry,
    ).start()
    registry.restore()
    servicer.ready.set()
    server.on_stop(before=registry.end_watches, after=registry.shutdown)
    server.set_serving()
    return server, servicer


def serve(settings: MapperSettings) -> None:
    server, _ = build_mapper_server(settings)
    server.run_until_signal()
