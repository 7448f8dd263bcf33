"""How a client reaches a server: plaintext or TLS (optionally with its own certificate), and
the bearer token sent with every call.

A token is a password: sent over plaintext, anyone on the path can read and replay it. So a
client refuses to send one over plaintext except to this machine (loopback addresses,
`localhost`, unix sockets), unless told `allow_insecure_token` (e.g. inside a network that
encrypts itself, such as a service mesh); otherwise it needs TLS.
"""

from __future__ import annotations

import collections
import ipaddress
from dataclasses import dataclass, field

import grpc

from fruitmap.errors import InvalidArgumentError
from fruitmap.rpc.tls import channel_credentials
from fruitmap.rpc.tokens import client_token


@dataclass(frozen=True)
class ClientSecurity:
    """TLS and token settings of a client. TLS is on with `tls`, or when a CA file or a client
    certificate is given; `tls_server_name` checks the certificate against that name instead
    of the target's host (a server reached by IP address or through a tunnel)."""

    tls: bool = False
    tls_ca: str | None = None
    tls_client_cert: str | None = None
    tls_client_key: str | None = None
    tls_server_name: str | None = None
    token: str | None = field(default=None, repr=False)
    allow_insecure_token: bool = False

    @classmethod
    def from_options(
        cls, *, token_file: str | None = None, env: dict[str, str] | None = None, **options
    ) -> ClientSecurity:
        """From option values (None or "" = not given); the token from `token_file`, else
        FRUITMAP_TOKEN of `env` (None: the process environment; {}: none)."""
        given = {name: value for name, value in options.items() if value not in (None, "")}
        return cls(token=client_token(token_file, env), **given)

    @property
    def uses_tls(self) -> bool:
        return bool(self.tls or self.tls_ca or self.tls_client_cert or self.tls_client_key)

    def open_channel(self, target: str, options=()) -> grpc.Channel:
        """A channel to `target` with this security; raises InvalidArgumentError
        TOKEN_OVER_PLAINTEXT for a token that would cross the network in clear."""
        options = list(options)
        if self.tls_server_name:
            options.append(("grpc.ssl_target_name_override", self.tls_server_name))
        if self.uses_tls:
            credentials = channel_credentials(
                self.tls_ca, self.tls_client_cert, self.tls_client_key
            )
            channel = grpc.secure_channel(target, credentials, options=options)
        else:
            if self.token and not (self.allow_insecure_token or is_local_target(target)):
                raise InvalidArgumentError(
                    f"refusing to send a token in clear to {target}: use TLS (--tls-ca) or, on "
                    "a network that is encrypted anyway, --allow-insecure-token",
                    reason="TOKEN_OVER_PLAINTEXT",
                )
            channel = grpc.insecure_channel(target, options=options)
        if self.token:
            return grpc.intercept_channel(channel, _BearerToken(self.token))
        return channel


def is_local_target(target: str) -> bool:
    """Whether every address of a gRPC target is on this machine."""
    if target.startswith(("unix:", "unix-abstract:")):
        return True
    scheme, sep, rest = target.partition(":")
    if sep and scheme in ("ipv4", "ipv6"):
        hosts = [_host_of(address) for address in rest.split(",")]
    elif sep and scheme == "dns":
        hosts = [_host_of(rest.lstrip("/").rpartition("/")[2])]
    else:
        hosts = [_host_of(target)]
    return all(_is_loopback(host) for host in hosts)


def _host_of(address: str) -> str:
    if address.startswith("["):
        return address[1:].partition("]")[0]
    host, sep, port = address.rpartition(":")
    return host if sep and port.isdigit() and ":" not in host else address


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _CallDetails(
    collections.namedtuple(
        "_CallDetails", ("method", "timeout", "metadata", "credentials", "wait_for_ready")
    ),
    grpc.ClientCallDetails,
):
    """The details of a call, with the token added to its metadata."""


class _BearerToken(
    grpc.UnaryUnaryClientInterceptor,
    grpc.UnaryStreamClientInterceptor,
    grpc.StreamUnaryClientInterceptor,
    grpc.StreamStreamClientInterceptor,
):
    """Adds `authorization: Bearer <token>` to every call of a channel. Metadata rather than
    gRPC's access-token call credentials, which only exist on TLS channels: the same code
    serves the loopback plaintext case."""

    def __init__(self, token: str):
        self._header = ("authorization", f"Bearer {token}")

    def __repr__(self) -> str:
        return "_BearerToken(<hidden>)"

    def _with_token(self, details):
        metadata = [*(details.metadata or ()), self._header]
        return _CallDetails(
            details.method,
            details.timeout,
            metadata,
            details.credentials,
            getattr(details, "wait_for_ready", None),
        )

    def intercept_unary_unary(self, continuation, client_call_details, request):
        return continuation(self._with_token(client_call_details), request)

    def intercept_unary_stream(self, continuation, client_call_details, request):
        return continuation(self._with_token(client_call_details), request)

    def intercept_stream_unary(self, continuation, client_call_details, request_iterator):
        return continuation(self._with_token(client_call_details), request_iterator)

    def intercept_stream_stream(self, continuation, client_call_details, request_iterator):
        return continuation(self._with_token(client_call_details), request_iterator)
