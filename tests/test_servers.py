"""Both servers for real: health, reflection, limits, unknown methods, errors with details."""

from __future__ import annotations

import grpc
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings, MapperSettings
from fruitmap.mapper.server import build_mapper_server
from fruitmap.rpc.arrays import ndarray_to_proto
from fruitmap.rpc.status import error_info_from
from fruitmap.v1 import completer_pb2, completer_pb2_grpc, mapper_pb2, mapper_pb2_grpc


@pytest.fixture
def completer_server():
    settings = CompleterSettings(host="127.0.0.1", port=0, max_message_mib=1.0, grace_s=0.5)
    server, _ = build_completer_server(settings, prior_store=PriorStore({}))
    yield server
    server.stop(0)


@pytest.fixture
def mapper_server():
    server, _ = build_mapper_server(MapperSettings(host="127.0.0.1", port=0, grace_s=0.5))
    yield server
    server.stop(0)


def channel_to(server) -> grpc.Channel:
    return grpc.insecure_channel(f"127.0.0.1:{server.port}")


@pytest.mark.parametrize("which", ["completer", "mapper"])
def test_health_answers_serving(which, completer_server, mapper_server):
    server = completer_server if which == "completer" else mapper_server
    with channel_to(server) as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        for name in ["", *server.service_names]:
            reply = stub.Check(health_pb2.HealthCheckRequest(service=name), timeout=5)
            assert reply.status == health_pb2.HealthCheckResponse.SERVING


def test_health_is_not_serving_after_stop_begins(mapper_server):
    with channel_to(mapper_server) as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        mapper_server.health.enter_graceful_shutdown()
        reply = stub.Check(health_pb2.HealthCheckRequest(service=""), timeout=5)
        assert reply.status == health_pb2.HealthCheckResponse.NOT_SERVING


def list_services(server) -> set[str]:
    with channel_to(server) as channel:
        stub = reflection_pb2_grpc.ServerReflectionStub(channel)
        request = reflection_pb2.ServerReflectionRequest(list_services="")
        (reply,) = list(stub.ServerReflectionInfo(iter([request]), timeout=5))
        return {service.name for service in reply.list_services_response.service}


def test_reflection_lists_the_services(completer_server, mapper_server):
    assert "fruitmap.v1.CompleterService" in list_services(completer_server)
    assert "fruitmap.v1.MapperService" in list_services(mapper_server)
    assert "grpc.health.v1.Health" in list_services(mapper_server)


def test_reflection_serves_the_file_descriptors(completer_server):
    with channel_to(completer_server) as channel:
        stub = reflection_pb2_grpc.ServerReflectionStub(channel)
        request = reflection_pb2.ServerReflectionRequest(
            file_containing_symbol="fruitmap.v1.CompleterService"
        )
        (reply,) = list(stub.ServerReflectionInfo(iter([request]), timeout=5))
        assert reply.file_descriptor_response.file_descriptor_proto


def test_oversize_message_gets_resource_exhausted(completer_server):
    big = ndarray_to_proto(bytearray(2 * 1024 * 1024))  # 2 MiB > the 1 MiB limit set above
    request = completer_pb2.CompleteRequest(species="sweet_pepper", points=big)
    with channel_to(completer_server) as channel:
        stub = completer_pb2_grpc.CompleterServiceStub(channel)
        with pytest.raises(grpc.RpcError) as error:
            stub.Complete(request, timeout=10)
    assert error.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED


def test_unknown_method_gets_unimplemented(completer_server):
    with channel_to(completer_server) as channel:
        call = channel.unary_unary(
            "/fruitmap.v1.CompleterService/NoSuchMethod",
            request_serializer=lambda message: b"",
            response_deserializer=lambda data: data,
        )
        with pytest.raises(grpc.RpcError) as error:
            call(b"", timeout=5)
    assert error.value.code() == grpc.StatusCode.UNIMPLEMENTED


def test_an_unknown_session_is_not_found_with_its_reason(mapper_server):
    with channel_to(mapper_server) as channel:
        stub = mapper_pb2_grpc.MapperServiceStub(channel)
        with pytest.raises(grpc.RpcError) as error:
            stub.GetSession(mapper_pb2.GetSessionRequest(session_id="nope"), timeout=5)
    assert error.value.code() == grpc.StatusCode.NOT_FOUND
    assert error_info_from(error.value).reason == "UNKNOWN_SESSION"


def test_server_info_reports_versions_and_limits(completer_server):
    with channel_to(completer_server) as channel:
        stub = completer_pb2_grpc.CompleterServiceStub(channel)
        info = stub.GetServerInfo(completer_pb2.GetServerInfoRequest(), timeout=5)
    assert info.api_version == "fruitmap.v1"
    assert info.max_concurrent_requests == 1  # the default (decision 028)
    assert info.active_requests == 0
