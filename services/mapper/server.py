"""Builds and runs a mapper server."""

from __future__ import annotations

from fruitmap.config import MapperSettings
from fruitmap.mapper.servicer import MapperServicer
from fruitmap.rpc.server import FruitmapServer, MiB, ServerOptions
from fruitmap.v1 import mapper_pb2, mapper_pb2_grpc

SERVICE_NAME = mapper_pb2.DESCRIPTOR.services_by_name["MapperService"].full_name


def build_mapper_server(settings: MapperSettings) -> tuple[FruitmapServer, MapperServicer]:
    """A started mapper server, SERVING once its state is ready."""
    options = ServerOptions(
        host=settings.host,
        port=settings.port,
        max_message_bytes=int(settings.max_message_mib * MiB),
        max_workers=settings.max_workers,
        grace_s=settings.grace_s,
    )
    servicer = MapperServicer()
    server = FruitmapServer(
        options,
        lambda s: mapper_pb2_grpc.add_MapperServiceServicer_to_server(servicer, s),
        [SERVICE_NAME],
    ).start()
    server.set_serving()
    return server, servicer


def serve(settings: MapperSettings) -> None:
    server, _ = build_mapper_server(settings)
    server.run_until_signal()
