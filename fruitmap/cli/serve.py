"""`fruitmap serve completer|mapper`: run a gRPC server until SIGTERM / SIGINT."""

from __future__ import annotations

import argparse

from fruitmap.cli.client_options import add_client_security_arguments, client_security_dests


def add_species_arguments(parser: argparse.ArgumentParser, *, completer: str) -> None:
    """--priors-dir and --species-definition: the species a mapper knows beside the shipped
    ones (fruitmap.mapper.species_table)."""
    parser.add_argument(
        "--priors-dir",
        metavar="DIR",
        help="the mapper knows the species of every *.pt prior file in DIR (their definitions), "
        f"and {completer} serves them",
    )
    parser.add_argument(
        "--species-definition",
        action="append",
        dest="species_definitions",
        metavar="FILE",
        help="a species definition file (YAML or JSON) the mapper knows; wins over a prior "
        "file's definition of the same name (repeatable)",
    )


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="YAML config file (section `completer:` / `mapper:`)")
    parser.add_argument(
        "--host",
        help="address to bind (default 127.0.0.1, this machine only; 0.0.0.0 or [::] to serve "
        "the network)",
    )
    parser.add_argument("--port", type=int, help="port to bind; 0 picks a free one")
    parser.add_argument("--max-message-mib", type=float, help="max message size (default 64)")
    parser.add_argument("--max-workers", type=int, help="gRPC handler threads")
    parser.add_argument("--grace-s", type=float, help="grace period on shutdown (default 10)")
    parser.add_argument(
        "--drain-s",
        type=float,
        help="on SIGTERM, health says NOT_SERVING this long before the server stops (default 5)",
    )
    parser.add_argument(
        "--metrics-port", type=int, help="serve Prometheus metrics on this port (default 0: off)"
    )
    parser.add_argument("--metrics-host", help="address of the metrics port (default: --host)")
    parser.add_argument(
        "--log-format", choices=["text", "json"], help="text (default) or json: one object a line"
    )
    _add_security(parser)


def _add_security(parser: argparse.ArgumentParser) -> None:
    """TLS, tokens and the per-peer limit of a server (docs/operations.md, "Security")."""
    group = parser.add_argument_group("security (default: plaintext, no token, no peer limit)")
    group.add_argument("--tls-cert", metavar="FILE", help="PEM certificate chain: serve TLS")
    group.add_argument("--tls-key", metavar="FILE", help="PEM private key of --tls-cert")
    group.add_argument(
        "--tls-client-ca",
        metavar="FILE",
        help="PEM CA: mutual TLS, every client must present a certificate it signed",
    )
    group.add_argument(
        "--token-file",
        metavar="FILE",
        help="bearer tokens accepted, one a line (re-read when it changes); default: "
        "FRUITMAP_TOKEN, else no token needed",
    )
    group.add_argument(
        "--max-calls-per-peer",
        type=int,
        metavar="N",
        help="calls at once per client (certificate or address), more get RESOURCE_EXHAUSTED "
        "PEER_LIMIT; default 0: no limit",
    )


def register(subparsers) -> None:
    serve = subparsers.add_parser("serve", help="run a fruitmap gRPC server")
    which = serve.add_subparsers(dest="service", metavar="SERVICE", required=True)

    completer = which.add_parser("completer", help="the stateless completer service")
    _add_common(completer)
    completer.add_argument(
        "--max-concurrent",
        type=int,
        dest="max_concurrent_requests",
        help="completions at once (default 1: run one worker per core); more get "
        "RESOURCE_EXHAUSTED",
    )
    completer.add_argument(
        "--max-request-s",
        type=float,
        help="wall time one completion may use (default 60); beyond: RESOURCE_EXHAUSTED "
        "WORK_BUDGET_EXCEEDED",
    )
    completer.add_argument("--device", help="torch device: cpu (default) or cuda")
    completer.add_argument(
        "--torch-threads", type=int, help="torch threads per completion (default 1)"
    )
    completer.add_argument(
        "--prior",
        action="append",
        dest="prior_files",
        help="extra prior file to serve (repeatable)",
    )
    completer.add_argument(
        "--priors-dir", help="serve every *.pt prior file in this folder too (one per species)"
    )
    completer.set_defaults(func=_run_completer)

    mapper = which.add_parser("mapper", help="the stateful mapper service")
    _add_common(mapper)
    mapper.add_argument(
        "--completer",
        action="append",
        dest="completers",
        help="completer address HOST:PORT (repeatable) or a dns:///NAME:PORT; 'none': map only "
        "(fruits stay frozen); default: the completer in this process",
    )
    mapper.add_argument("--data-dir", help="where sessions are checkpointed (and restored from)")
    mapper.add_argument(
        "--checkpoint-every", type=int, dest="checkpoint_every_frames", help="frames (default 50)"
    )
    mapper.add_argument("--max-sessions", type=int, help="open sessions at most (default 64)")
    mapper.add_argument(
        "--completion-workers", type=int, help="completions in flight per session (default 2)"
    )
    mapper.add_argument("--device", help="torch device of the in-process completer")
    add_species_arguments(mapper, completer="the in-process completer")
    add_client_security_arguments(
        mapper, prefix="completer-", server="the completers (--completer)", token_env=False
    )
    mapper.set_defaults(func=_run_mapper)


_COMMON = (
    "host",
    "port",
    "max_message_mib",
    "max_workers",
    "grace_s",
    "drain_s",
    "metrics_port",
    "metrics_host",
    "log_format",
    "tls_cert",
    "tls_key",
    "tls_client_ca",
    "token_file",
    "max_calls_per_peer",
)


def _flags(args, names) -> dict:
    return {name: getattr(args, name, None) for name in (*_COMMON, *names)}


def _configure_logging(settings, args) -> None:
    from fruitmap.log_format import configure_logging

    # --log-level beats the settings' log_level unless left at its default.
    level = settings.log_level if args.log_level == "INFO" else args.log_level
    configure_logging(level, settings.log_format)


def _run_completer(args) -> int:
    from fruitmap.completer.server import serve
    from fruitmap.config import CompleterSettings, load_settings

    names = (
        "max_concurrent_requests",
        "max_request_s",
        "device",
        "torch_threads",
        "prior_files",
        "priors_dir",
    )
    flags = _flags(args, names)
    settings = load_settings(CompleterSettings, args.config, **flags)
    _configure_logging(settings, args)
    serve(settings)
    return 0


def _run_mapper(args) -> int:
    from fruitmap.config import MapperSettings, load_settings
    from fruitmap.mapper.server import serve

    names = (
        "completers",
        "data_dir",
        "checkpoint_every_frames",
        "max_sessions",
        "completion_workers",
        "device",
        "priors_dir",
        "species_definitions",
        *client_security_dests("completer-"),
    )
    settings = load_settings(MapperSettings, args.config, **_flags(args, names))
    _configure_logging(settings, args)
    serve(settings)
    return 0
