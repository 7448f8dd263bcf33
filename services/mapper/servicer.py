"""MapperService. Sessions, frame streaming and the fruit inventory come with the mapper issue;
until then every RPC answers UNIMPLEMENTED (the generated base class), never a fake result."""

from __future__ import annotations

from fruitmap.v1 import mapper_pb2_grpc


class MapperServicer(mapper_pb2_grpc.MapperServiceServicer):
    """The mapper's RPCs; not implemented yet (see the module docstring)."""
