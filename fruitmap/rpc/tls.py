"""TLS material from PEM files: a server's certificate and key, the CAs a side trusts.

Files are read when a server or channel is built (a renewed certificate takes a restart, done
replica by replica). Errors name the file and what it should be, never its content.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import grpc

from fruitmap.errors import InvalidArgumentError


def read_pem(path: str | Path, what: str) -> bytes:
    """The PEM file at `path`, `what` naming it in errors (InvalidArgumentError BAD_TLS_FILE)."""
    try:
        data = Path(path).read_bytes()
    except OSError as error:
        raise InvalidArgumentError(
            f"{what} {path}: {error.strerror or type(error).__name__}", reason="BAD_TLS_FILE"
        ) from None
    if b"-----BEGIN " not in data:
        raise InvalidArgumentError(f"{what} {path}: not a PEM file", reason="BAD_TLS_FILE")
    return data


@dataclass(frozen=True)
class ServerTls:
    """A server's TLS: its certificate chain and key, and with `client_ca_file` mutual TLS
    (every client must present a certificate that CA signed)."""

    cert_file: str
    key_file: str
    client_ca_file: str | None = None

    @property
    def mutual(self) -> bool:
        return bool(self.client_ca_file)

    def credentials(self) -> grpc.ServerCredentials:
        pair = (
            read_pem(self.key_file, "TLS key file"),
            read_pem(self.cert_file, "TLS certificate file"),
        )
        client_ca = read_pem(self.client_ca_file, "TLS client CA file") if self.mutual else None
        return grpc.ssl_server_credentials(
            [pair], root_certificates=client_ca, require_client_auth=self.mutual
        )


def channel_credentials(
    ca_file: str | None = None, cert_file: str | None = None, key_file: str | None = None
) -> grpc.ChannelCredentials:
    """A client's TLS: trust `ca_file` (None: the system's roots), present `cert_file` and
    `key_file` for mutual TLS."""
    if bool(cert_file) != bool(key_file):
        raise InvalidArgumentError(
            "a client certificate needs its key and the key its certificate", reason="BAD_TLS"
        )
    return grpc.ssl_channel_credentials(
        root_certificates=read_pem(ca_file, "TLS CA file") if ca_file else None,
        private_key=read_pem(key_file, "TLS client key file") if key_file else None,
        certificate_chain=read_pem(cert_file, "TLS client certificate file") if cert_file else None,
    )
