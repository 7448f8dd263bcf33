"""What a server's settings say about its security, as ServerOptions fields.

TLS when a certificate and key are given (mutual TLS with a client CA); bearer tokens from the
token file, else from FRUITMAP_TOKEN, else none (any caller is served); a per-peer call limit.
"""

from __future__ import annotations

from fruitmap.config import ServerSettings
from fruitmap.rpc.tls import ServerTls
from fruitmap.rpc.tokens import TokenSet


def security_options(settings: ServerSettings, env: dict[str, str] | None = None) -> dict:
    """`tls`, `tokens` and `max_calls_per_peer` for ServerOptions (`env`: None = the process
    environment, read for FRUITMAP_TOKEN when there is no token file)."""
    tls = None
    if settings.tls_cert:
        tls = ServerTls(settings.tls_cert, settings.tls_key, settings.tls_client_ca or None)
    if settings.token_file:
        tokens = TokenSet.from_file(settings.token_file)
    else:
        tokens = TokenSet.from_env(env)
    return {"tls": tls, "tokens": tokens, "max_calls_per_peer": settings.max_calls_per_peer}
