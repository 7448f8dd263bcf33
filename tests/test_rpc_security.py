"""TLS, mutual TLS, bearer tokens and the per-peer limit, through real servers in this process.

A throwaway certificate authority signs the server's certificate (localhost, 127.0.0.1) and
the clients' ("robot-1", "robot-2"); a second CA signs a certificate no server trusts.
"""

from __future__ import annotations

import datetime
import ipaddress
import logging
import os
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace

import grpc
import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

from fruitmap import errors
from fruitmap.cli import serve as serve_cli
from fruitmap.cli.client_options import client_security_from_args
from fruitmap.cli.main import build_parser
from fruitmap.clients.completer_client import CompleterClient, domain_error
from fruitmap.clients.mapper_client import MapperClient
from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.server import build_completer_server
from fruitmap.config import CompleterSettings, MapperSettings, load_settings
from fruitmap.mapper.server import build_mapper_server, completer_security
from fruitmap.rpc import request_id
from fruitmap.rpc import status as rpc_status
from fruitmap.rpc.client_security import ClientSecurity, is_local_target
from fruitmap.rpc.peer_limit import address_without_port
from fruitmap.rpc.retry import RetryPolicy, RetryStats, call_with_retries
from fruitmap.rpc.server_security import security_options
from fruitmap.rpc.status import error_info_from, retry_delay_s_from
from fruitmap.rpc.tokens import TokenSet, parse_tokens
from fruitmap.v1 import completer_pb2, completer_pb2_grpc, mapper_pb2, mapper_pb2_grpc

TOKEN = "robot-token-0123456789abcdef"
NEXT_TOKEN = "rotated-token-fedcba9876543210"
WRONG_TOKEN = "guessed-token-000000000000000"


# -- a throwaway PKI ------------------------------------------------------------------------------


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _certificate(subject, issuer, public_key, signing_key, extensions):
    now = datetime.datetime.now(datetime.UTC)
    builder = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(issuer)
        .public_key(public_key)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(hours=1))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public_key), critical=False)
    )
    for extension, critical in extensions:
        builder = builder.add_extension(extension, critical=critical)
    return builder.sign(signing_key, hashes.SHA256())


def _write(folder: Path, name: str, certificate, key) -> tuple[str, str]:
    cert_path, key_path = folder / f"{name}.pem", folder / f"{name}.key"
    cert_path.write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
    key_path.write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )
    return str(cert_path), str(key_path)


class _Authority:
    def __init__(self, folder: Path, name: str):
        self.folder = folder
        self.key = ec.generate_private_key(ec.SECP256R1())
        self.certificate = _certificate(
            _name(name),
            _name(name),
            self.key.public_key(),
            self.key,
            [(x509.BasicConstraints(ca=True, path_length=None), True)],
        )
        self.cert_file, _ = _write(folder, name, self.certificate, self.key)

    def issue(self, common_name: str, *, server: bool) -> tuple[str, str]:
        key = ec.generate_private_key(ec.SECP256R1())
        usage = ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH
        extensions = [
            (x509.BasicConstraints(ca=False, path_length=None), True),
            (x509.ExtendedKeyUsage([usage]), False),
            (
                x509.AuthorityKeyIdentifier.from_issuer_public_key(self.key.public_key()),
                False,
            ),
        ]
        if server:
            names = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
            extensions.append((x509.SubjectAlternativeName(names), False))
        certificate = _certificate(
            _name(common_name), self.certificate.subject, key.public_key(), self.key, extensions
        )
        return _write(self.folder, common_name, certificate, key)


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pki")
    ca, other_ca = _Authority(folder, "fruitmap-test-ca"), _Authority(folder, "other-ca")
    return SimpleNamespace(
        ca=ca.cert_file,
        other_ca=other_ca.cert_file,
        server=ca.issue("localhost", server=True),
        robot_1=ca.issue("robot-1", server=False),
        robot_2=ca.issue("robot-2", server=False),
        stranger=other_ca.issue("stranger", server=False),
    )


@pytest.fixture(autouse=True)
def no_token_in_environment(monkeypatch):
    monkeypatch.delenv("FRUITMAP_TOKEN", raising=False)


@pytest.fixture
def token_file(tmp_path) -> Path:
    path = tmp_path / "tokens"
    path.write_text(f"# the robots' tokens\n{TOKEN}\n\n{NEXT_TOKEN}\n")
    return path


def _tls(pki, *, mutual: bool = False) -> dict:
    cert, key = pki.server
    return {"tls_cert": cert, "tls_key": key, "tls_client_ca": pki.ca if mutual else ""}


def _client(pki, cert=None, **options) -> ClientSecurity:
    """TLS trusting the test CA, presenting `cert` (a (certificate, key) pair) if given."""
    certificate, key = cert or (None, None)
    return ClientSecurity(tls_ca=pki.ca, tls_client_cert=certificate, tls_client_key=key, **options)


@contextmanager
def completer_server(**settings):
    settings = CompleterSettings(host="127.0.0.1", port=0, grace_s=0.0, **settings)
    server, _ = build_completer_server(settings, prior_store=PriorStore({}))
    try:
        yield server
    finally:
        server.stop(0)


@contextmanager
def mapper_server(**settings):
    # No completer: these tests never complete a fruit, and none is loaded.
    settings = MapperSettings(host="127.0.0.1", port=0, grace_s=0, completers=["none"], **settings)
    server, _ = build_mapper_server(settings)
    try:
        yield server
    finally:
        server.stop(0)


def _address(server) -> str:
    return f"127.0.0.1:{server.port}"


def _server_info(server, security: ClientSecurity):
    """GetServerInfo on a bare stub (no retries): the status as the transport gave it."""
    with security.open_channel(_address(server)) as channel:
        stub = completer_pb2_grpc.CompleterServiceStub(channel)
        return stub.GetServerInfo(completer_pb2.GetServerInfoRequest(), timeout=5)


def _health(channel) -> int:
    reply = health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(), timeout=5)
    return reply.status


# -- TLS ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost"])
def test_tls_serves_a_client_that_trusts_its_ca(pki, host):
    with completer_server(**_tls(pki)) as server:
        target = f"{host}:{server.port}"
        with CompleterClient(target, timeout_s=10, security=_client(pki)) as client:
            assert client.list_priors() == []
            assert client.server_info().api_version == "fruitmap.v1"


@pytest.mark.parametrize(
    "security",
    [
        ClientSecurity(),  # plaintext
        ClientSecurity(tls=True),  # the system's CAs, which did not sign the test CA
        "other CA",
    ],
    ids=["plaintext", "system CAs", "other CA"],
)
def test_tls_is_unavailable_to_a_client_that_does_not_trust_it(pki, security):
    security = ClientSecurity(tls_ca=pki.other_ca) if security == "other CA" else security
    with completer_server(**_tls(pki)) as server, pytest.raises(grpc.RpcError) as caught:
        _server_info(server, security)
    assert caught.value.code() == grpc.StatusCode.UNAVAILABLE


def test_a_server_name_override_checks_the_certificate_against_that_name(pki):
    with completer_server(**_tls(pki)) as server:
        assert _server_info(server, _client(pki, tls_server_name="localhost")).api_version
        with pytest.raises(grpc.RpcError) as caught:
            _server_info(server, _client(pki, tls_server_name="not-the-server.example"))
    assert caught.value.code() == grpc.StatusCode.UNAVAILABLE


# -- mutual TLS -----------------------------------------------------------------------------------


def test_mutual_tls_serves_a_client_with_a_certificate_of_its_ca(pki):
    security = _client(pki, pki.robot_1)
    with (
        mapper_server(**_tls(pki, mutual=True)) as server,
        MapperClient(_address(server), security=security) as client,
    ):
        assert client.list_sessions() == []


@pytest.mark.parametrize("who", ["no certificate", "certificate of another CA"])
def test_mutual_tls_is_unavailable_without_a_certificate_it_trusts(pki, who):
    cert = None if who == "no certificate" else pki.stranger
    with completer_server(**_tls(pki, mutual=True)) as server, pytest.raises(grpc.RpcError) as e:
        _server_info(server, _client(pki, cert))
    assert e.value.code() == grpc.StatusCode.UNAVAILABLE


# -- bearer tokens --------------------------------------------------------------------------------


def test_every_token_of_the_file_is_accepted(token_file):
    with completer_server(token_file=str(token_file)) as server:
        for token in (TOKEN, NEXT_TOKEN):
            assert _server_info(server, ClientSecurity(token=token)).api_version


@pytest.mark.parametrize(
    ("token", "reason"), [(None, "TOKEN_MISSING"), (WRONG_TOKEN, "TOKEN_REJECTED")]
)
def test_a_missing_or_wrong_token_is_unauthenticated_with_its_reason(token_file, token, reason):
    with completer_server(token_file=str(token_file)) as server:
        security = ClientSecurity(token=token)
        with CompleterClient(_address(server), timeout_s=10, security=security) as client:
            with pytest.raises(errors.UnauthenticatedError) as caught:
                client.list_priors()
            assert client.retry_stats.retries_busy + client.retry_stats.retries_unavailable == 0
    assert caught.value.reason == reason
    assert WRONG_TOKEN not in caught.value.message


def test_a_changed_token_file_is_read_again(token_file):
    with completer_server(token_file=str(token_file)) as server:
        assert _server_info(server, ClientSecurity(token=TOKEN)).api_version
        token_file.write_text(f"{NEXT_TOKEN}\n")  # TOKEN retired
        stamp = token_file.stat().st_mtime_ns + 1_000_000_000  # a coarse clock could miss it
        os.utime(token_file, ns=(stamp, stamp))
        with pytest.raises(grpc.RpcError) as caught:
            _server_info(server, ClientSecurity(token=TOKEN))
        assert error_info_from(caught.value).reason == "TOKEN_REJECTED"
        assert _server_info(server, ClientSecurity(token=NEXT_TOKEN)).api_version


def test_the_server_takes_its_tokens_from_fruitmap_token_without_a_file():
    options = security_options(CompleterSettings(), env={"FRUITMAP_TOKEN": TOKEN})
    assert options["tokens"].accepts(TOKEN) and not options["tokens"].accepts(WRONG_TOKEN)
    assert security_options(CompleterSettings(), env={})["tokens"] is None


def test_token_and_tls_together(pki, token_file):
    with mapper_server(token_file=str(token_file), **_tls(pki)) as server:
        with MapperClient(_address(server), security=_client(pki, token=TOKEN)) as client:
            client.create_session(session_id="row-1")
            assert [s.session_id for s in client.list_sessions()] == ["row-1"]
        with (
            MapperClient(_address(server), security=_client(pki)) as client,
            pytest.raises(errors.UnauthenticatedError, match="needs a bearer token"),
        ):
            client.list_sessions()


def test_the_mapper_reaches_its_completers_with_its_completer_options(pki, token_file):
    from fruitmap.mapper.server import _completer

    with completer_server(token_file=str(token_file), **_tls(pki, mutual=True)) as server:
        client_cert, client_key = pki.robot_1
        settings = MapperSettings(
            completers=[_address(server)],
            completer_tls_ca=pki.ca,
            completer_tls_client_cert=client_cert,
            completer_tls_client_key=client_key,
            completer_token_file=str(token_file),
        )
        remote = _completer(settings)
        try:
            assert remote._client.server_info().api_version == "fruitmap.v1"
        finally:
            remote.close()


def test_health_needs_no_token_and_reflection_needs_the_token(pki, token_file):
    request = reflection_pb2.ServerReflectionRequest(list_services="")
    with mapper_server(token_file=str(token_file), **_tls(pki)) as server:
        with _client(pki).open_channel(_address(server)) as channel:
            assert _health(channel) == health_pb2.HealthCheckResponse.SERVING
            stub = reflection_pb2_grpc.ServerReflectionStub(channel)
            with pytest.raises(grpc.RpcError) as caught:
                list(stub.ServerReflectionInfo(iter([request]), timeout=5))
            assert caught.value.code() == grpc.StatusCode.UNAUTHENTICATED
        with _client(pki, token=TOKEN).open_channel(_address(server)) as channel:
            stub = reflection_pb2_grpc.ServerReflectionStub(channel)
            (reply,) = list(stub.ServerReflectionInfo(iter([request]), timeout=5))
    names = {service.name for service in reply.list_services_response.service}
    assert "fruitmap.v1.MapperService" in names


def test_anonymous_health_watches_cannot_take_the_handler_threads(token_file):
    """Open Watch streams hold handler threads and need no token: the server keeps a quarter
    of its threads for them at most, and a peer's Watches count against its limit."""
    with (
        mapper_server(token_file=str(token_file), max_workers=8) as server,
        grpc.insecure_channel(_address(server)) as channel,
    ):
        health = health_pb2_grpc.HealthStub(channel)
        watches = [health.Watch(health_pb2.HealthCheckRequest(), timeout=30) for _ in range(2)]
        for watch in watches:
            assert next(watch).status == health_pb2.HealthCheckResponse.SERVING
        with pytest.raises(grpc.RpcError) as caught:
            next(health.Watch(health_pb2.HealthCheckRequest(), timeout=5))
        assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        assert error_info_from(caught.value).reason == "HEALTH_WATCH_LIMIT"
        assert _health(channel) == health_pb2.HealthCheckResponse.SERVING  # Check is served
        for watch in watches:
            watch.cancel()
    with (
        mapper_server(max_calls_per_peer=1) as server,
        grpc.insecure_channel(_address(server)) as channel,
    ):
        watch = health_pb2_grpc.HealthStub(channel).Watch(health_pb2.HealthCheckRequest())
        assert next(watch).status == health_pb2.HealthCheckResponse.SERVING
        assert error_info_from(_wait_refused(channel)).reason == "PEER_LIMIT"
        assert _health(channel) == health_pb2.HealthCheckResponse.SERVING
        watch.cancel()


def test_tokens_never_reach_the_logs(token_file, caplog, monkeypatch):
    # A fresh rejection log: the rate limit shared by the process may be spent by other tests.
    monkeypatch.setattr(rpc_status, "_rejections", rpc_status._RejectionLog())
    with caplog.at_level(logging.DEBUG), completer_server(token_file=str(token_file)) as server:
        for token in (TOKEN, WRONG_TOKEN, None):
            try:
                _server_info(server, ClientSecurity(token=token))
            except grpc.RpcError as rpc_error:
                assert WRONG_TOKEN not in str(domain_error(rpc_error))
    assert "TOKEN_REJECTED" in caplog.text and "TOKEN_MISSING" in caplog.text  # they were logged
    for secret in (TOKEN, NEXT_TOKEN, WRONG_TOKEN):
        assert secret not in caplog.text
    assert TOKEN not in repr(TokenSet.from_file(token_file))
    assert TOKEN not in repr(ClientSecurity(token=TOKEN))


def test_a_refusal_line_names_the_call_s_request_id_and_a_clipped_method(
    token_file, caplog, monkeypatch
):
    monkeypatch.setattr(rpc_status, "_rejections", rpc_status._RejectionLog())
    invented = "/" + "A" * 7000
    with (
        caplog.at_level(logging.INFO),
        completer_server(token_file=str(token_file)) as server,
        grpc.insecure_channel(_address(server)) as channel,
    ):
        call = channel.unary_unary(invented)
        with pytest.raises(grpc.RpcError) as caught:
            call(b"", timeout=5, metadata=request_id.metadata("robot-3.call-9"))
    assert caught.value.code() == grpc.StatusCode.UNAUTHENTICATED
    (line,) = [r for r in caplog.records if "TOKEN_MISSING" in r.getMessage()]
    assert line.request_id == "robot-3.call-9"
    assert len(line.getMessage()) < 500


def test_a_bad_token_is_refused_without_being_shown(tmp_path):
    with pytest.raises(errors.InvalidArgumentError) as caught:
        parse_tokens("short-secret\n", "token file t")
    assert caught.value.reason == "BAD_TOKEN" and "short-secret" not in caught.value.message
    with pytest.raises(errors.InvalidArgumentError, match="holds no token"):
        TokenSet.from_file(_written(tmp_path / "empty", "# nothing yet\n"))


def _written(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("target", "local"),
    [
        ("127.0.0.1:50051", True),
        ("localhost:50051", True),
        ("[::1]:50051", True),
        ("ipv4:127.0.0.1:1,127.0.0.2:2", True),
        ("unix:/tmp/fruitmap.sock", True),
        ("10.0.0.7:50051", False),
        ("ipv4:127.0.0.1:1,10.0.0.7:2", False),
        ("dns:///completer.farm:50051", False),
        ("completer:50051", False),
    ],
)
def test_which_targets_are_this_machine(target, local):
    assert is_local_target(target) is local


def test_a_token_crosses_the_network_in_clear_only_when_allowed(pki):
    with pytest.raises(errors.InvalidArgumentError) as caught:
        ClientSecurity(token=TOKEN).open_channel("10.0.0.7:50051")
    assert caught.value.reason == "TOKEN_OVER_PLAINTEXT"
    ClientSecurity(token=TOKEN, allow_insecure_token=True).open_channel("10.0.0.7:50051").close()
    _client(pki, token=TOKEN).open_channel("10.0.0.7:50051").close()  # over TLS
    ClientSecurity(token=TOKEN).open_channel("127.0.0.1:50051").close()


# -- the per-peer limit ---------------------------------------------------------------------------


def _list_sessions(channel, timeout_s: float = 5.0):
    stub = mapper_pb2_grpc.MapperServiceStub(channel)
    return stub.ListSessions(mapper_pb2.ListSessionsRequest(), timeout=timeout_s)


def _wait_refused(channel) -> grpc.RpcError:
    """The PEER_LIMIT refusal of ListSessions, once the stream opened before holds the slot."""
    deadline = time.monotonic() + 10
    while True:
        try:
            _list_sessions(channel)
        except grpc.RpcError as rpc_error:
            return rpc_error
        assert time.monotonic() < deadline, "the open stream never counted"
        time.sleep(0.05)


def test_a_peer_over_its_limit_is_told_to_retry_while_others_are_served(pki):
    with mapper_server(max_calls_per_peer=1, **_tls(pki, mutual=True)) as server:
        robot_1 = _client(pki, pki.robot_1).open_channel(_address(server))
        robot_2 = _client(pki, pki.robot_2).open_channel(_address(server))
        with robot_1, robot_2:
            stub = mapper_pb2_grpc.MapperServiceStub(robot_1)
            stub.CreateSession(mapper_pb2.CreateSessionRequest(session_id="row-1"), timeout=5)
            watch = stub.WatchFruits(mapper_pb2.WatchFruitsRequest(session_id="row-1"))
            refused = _wait_refused(robot_1)
            assert refused.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
            info = error_info_from(refused)
            assert (info.reason, info.metadata["limit"]) == ("PEER_LIMIT", "1")
            assert retry_delay_s_from(refused) > 0  # what the retrying clients wait on
            assert _health(robot_1) == health_pb2.HealthCheckResponse.SERVING  # probes exempt
            assert len(_list_sessions(robot_2).sessions) == 1  # another certificate, another peer

            # The retrying client waits until the stream ends, then gets its answer.
            threading.Timer(0.3, watch.cancel).start()
            stats = RetryStats()
            policy = RetryPolicy(budget_s=20)
            reply = call_with_retries(
                lambda timeout_s: _list_sessions(robot_1, timeout_s), policy, domain_error, stats
            )
            assert len(reply.sessions) == 1 and stats.retries_busy >= 1


def test_without_certificates_a_peer_is_its_address():
    assert address_without_port("ipv4:10.0.0.7:51234") == "10.0.0.7"
    # as gRPC writes peers: IPv6 brackets percent-encoded, IPv4 clients of a [::] server mapped
    assert address_without_port("ipv6:%5B::1%5D:51234") == "::1"
    assert address_without_port("ipv6:%5B::1%5D:51999") == "::1"
    assert address_without_port("ipv6:%5B::ffff:10.0.0.7%5D:40000") == "10.0.0.7"
    assert address_without_port("ipv6:%5Bfe80::1%5D:40000") == "fe80::1"
    with (
        mapper_server(max_calls_per_peer=1) as server,
        grpc.insecure_channel(_address(server)) as first,
        grpc.insecure_channel(_address(server)) as second,
    ):
        stub = mapper_pb2_grpc.MapperServiceStub(first)
        stub.CreateSession(mapper_pb2.CreateSessionRequest(session_id="row-1"), timeout=5)
        watch = stub.WatchFruits(mapper_pb2.WatchFruitsRequest(session_id="row-1"))
        # A second connection from the same address is the same peer.
        assert error_info_from(_wait_refused(second)).reason == "PEER_LIMIT"
        watch.cancel()
        deadline = time.monotonic() + 10
        while True:  # the slot is released when the server sees the cancellation
            try:
                assert len(_list_sessions(second).sessions) == 1
                break
            except grpc.RpcError:
                assert time.monotonic() < deadline
                time.sleep(0.05)


# -- settings and command lines -------------------------------------------------------------------


def test_security_settings_come_from_the_environment(monkeypatch, pki):
    cert, key = pki.server
    monkeypatch.setenv("FRUITMAP_COMPLETER_TLS_CERT", cert)
    monkeypatch.setenv("FRUITMAP_COMPLETER_TLS_KEY", key)
    monkeypatch.setenv("FRUITMAP_COMPLETER_TLS_CLIENT_CA", pki.ca)
    monkeypatch.setenv("FRUITMAP_COMPLETER_MAX_CALLS_PER_PEER", "3")
    settings = load_settings(CompleterSettings)
    options = security_options(settings, env={})
    assert options["tls"].mutual and options["tls"].cert_file == cert
    assert options["max_calls_per_peer"] == 3 and options["tokens"] is None


def test_tls_settings_that_do_not_go_together_are_rejected(pki):
    with pytest.raises(errors.InvalidArgumentError, match="tls_cert and tls_key go together"):
        load_settings(MapperSettings, tls_cert=pki.server[0])
    with pytest.raises(errors.InvalidArgumentError, match="mutual TLS"):
        load_settings(MapperSettings, tls_client_ca=pki.ca)


def test_a_file_that_is_not_pem_fails_the_start_naming_only_the_file(tmp_path, pki):
    secret = tmp_path / "key.txt"
    secret.write_text("not a key, but private all the same")
    with (
        pytest.raises(errors.InvalidArgumentError) as caught,
        completer_server(tls_cert=pki.server[0], tls_key=str(secret)),
    ):
        pass
    assert caught.value.reason == "BAD_TLS_FILE" and str(secret) in caught.value.message
    assert "private all the same" not in caught.value.message


def test_a_key_that_is_not_the_certificate_s_fails_the_start_naming_both_files(pki):
    certificate, _ = pki.server
    _, other_key = pki.robot_1  # a valid PEM key, of another certificate
    with (
        pytest.raises(errors.InvalidArgumentError) as caught,
        completer_server(tls_cert=certificate, tls_key=other_key),
    ):
        pass
    assert caught.value.reason == "BAD_TLS_FILE"
    assert certificate in caught.value.message and other_key in caught.value.message


def test_serve_mapper_takes_its_own_and_its_completers_security_options(
    monkeypatch, pki, token_file
):
    seen = {}
    monkeypatch.setattr("fruitmap.mapper.server.serve", lambda settings: seen.update(s=settings))
    monkeypatch.setattr(serve_cli, "_configure_logging", lambda *_: None, raising=False)
    cert, key = pki.server
    client_cert, client_key = pki.robot_1
    args = build_parser().parse_args(
        ["serve", "mapper", "--tls-cert", cert, "--tls-key", key, "--tls-client-ca", pki.ca,
         "--token-file", str(token_file), "--max-calls-per-peer", "4",
         "--completer", "10.0.0.7:50051", "--completer-tls-ca", pki.ca,
         "--completer-tls-client-cert", client_cert, "--completer-tls-client-key", client_key,
         "--completer-token-file", str(token_file)]
    )  # fmt: skip
    assert args.func(args) == 0
    settings = seen["s"]
    assert (settings.tls_client_ca, settings.max_calls_per_peer) == (pki.ca, 4)
    security = completer_security(settings)
    assert security.uses_tls and security.tls_client_cert == client_cert
    assert security.token == TOKEN  # a client sends the first token of its file


def test_client_commands_share_the_security_options(pki, token_file):
    parser = build_parser()
    complete = parser.parse_args(
        ["complete", "--points", "p.ply", "--species", "strawberry", "--out", "o",
         "--server", "10.0.0.7:50051", "--tls-ca", pki.ca, "--token-file", str(token_file)]
    )  # fmt: skip
    assert client_security_from_args(complete) == ClientSecurity(tls_ca=pki.ca, token=TOKEN)
    for command in (["stream", "--dataset", "d", "--server", "m:1"],
                    ["run", "--dataset", "d", "--out", "o", "--mapper", "m:1"]):  # fmt: skip
        args = parser.parse_args([*command, "--allow-insecure-token"])
        from_env = client_security_from_args(args, env={"FRUITMAP_TOKEN": NEXT_TOKEN})
        assert from_env == ClientSecurity(token=NEXT_TOKEN, allow_insecure_token=True)
