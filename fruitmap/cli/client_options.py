"""The options of every command that talks to a fruitmap server: TLS and the bearer token.

One helper for all of them (`fruitmap complete --server`, `stream`, `run --mapper/--completer`,
and with the prefix `completer-` the mapper server's own link to its completers), so the
options read the same everywhere.
"""

from __future__ import annotations

import argparse

from fruitmap.rpc.client_security import ClientSecurity

FIELDS = (
    "tls",
    "tls_ca",
    "tls_client_cert",
    "tls_client_key",
    "tls_server_name",
    "token_file",
    "allow_insecure_token",
)


def add_client_security_arguments(
    parser: argparse.ArgumentParser,
    *,
    prefix: str = "",
    server: str = "the server",
    token_env: bool = True,
) -> None:
    """Adds --[PREFIX]tls, --[PREFIX]tls-ca, ... (defaults None: a settings file or the
    environment may still set them); `token_env`: FRUITMAP_TOKEN is the token's fallback."""
    group = parser.add_argument_group(f"security of the connection to {server}")

    def add(name: str, **kwargs) -> None:
        group.add_argument(f"--{prefix}{name}", default=None, **kwargs)

    add("tls", action="store_true", help="TLS, trusting the system's CAs")
    add("tls-ca", metavar="FILE", help="TLS, trusting this PEM CA (a private CA)")
    add("tls-client-cert", metavar="FILE", help="PEM certificate to present (mutual TLS)")
    add("tls-client-key", metavar="FILE", help=f"PEM key of --{prefix}tls-client-cert")
    add("tls-server-name", metavar="NAME", help="name the server's certificate must carry")
    fallback = "; default: FRUITMAP_TOKEN" if token_env else ""
    add("token-file", metavar="FILE", help=f"bearer token to send (first line){fallback}")
    add(
        "allow-insecure-token",
        action="store_true",
        help="send the token even over plaintext to another machine (an encrypted network)",
    )


def client_security_dests(prefix: str = "") -> tuple[str, ...]:
    """The argparse dests of the options of `add_client_security_arguments(prefix=...)`."""
    return tuple(prefix.replace("-", "_") + name for name in FIELDS)


def client_security_from_args(args: argparse.Namespace, env=None) -> ClientSecurity:
    """The ClientSecurity of the (unprefixed) options; `env`: FRUITMAP_TOKEN's source (None:
    the process environment)."""
    values = {name: getattr(args, name, None) for name in FIELDS}
    return ClientSecurity.from_options(env=env, **values)
