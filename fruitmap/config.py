"""Server settings: defaults < optional YAML config file < environment variables < CLI flags.

The YAML file may hold a `completer:` and a `mapper:` section (or the keys of one server at the
top level). Environment variables use the prefixes FRUITMAP_COMPLETER_ and FRUITMAP_MAPPER_,
e.g. FRUITMAP_COMPLETER_PORT=50051.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, Literal

import yaml
from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, PydanticBaseSettingsSource, SettingsConfigDict

from fruitmap.errors import InvalidArgumentError


class ServerSettings(BaseSettings):
    """Settings every server has."""

    section: ClassVar[str] = ""

    # Loopback unless asked: a server reachable from the network must be exposed on purpose
    # (`--host 0.0.0.0`, as the container image does), ideally with TLS and tokens (below).
    host: str = Field("127.0.0.1", description="address to bind")
    port: int = Field(50051, ge=0, le=65535, description="port to bind; 0 picks a free one")
    max_message_mib: float = Field(64.0, gt=0, description="max gRPC message size, both ways")
    max_workers: int = Field(8, ge=1, description="gRPC handler threads")
    grace_s: float = Field(10.0, ge=0, description="grace period for in-flight calls on stop")
    # Long enough for a readiness probe (Kubernetes: every few seconds) to see NOT_SERVING and
    # for the load balancer to stop sending before the server stops taking calls.
    drain_s: float = Field(5.0, ge=0, le=600, description="NOT_SERVING this long before stopping")
    log_level: str = Field("INFO", description="DEBUG, INFO, WARNING or ERROR")
    log_format: Literal["text", "json"] = Field(
        "text", description="text, or json: one JSON object a line (fruitmap.log_format)"
    )
    # The Prometheus endpoint is off unless asked for: like the gRPC port, it is bound on
    # `host` (loopback by default) unless metrics_host says otherwise.
    metrics_port: int = Field(0, ge=0, le=65535, description="Prometheus /metrics port; 0 = off")
    metrics_host: str = Field("", description="address of /metrics; empty = `host`")
    # Security (docs/operations.md, "Security and exposure"): file paths only, never secrets
    # themselves, so no secret sits in a config file, a command line or a settings dump.
    tls_cert: str = Field("", description="PEM certificate chain; with tls_key the server is TLS")
    tls_key: str = Field("", description="PEM private key of tls_cert")
    tls_client_ca: str = Field("", description="PEM CA of client certificates: mutual TLS")
    token_file: str = Field(
        "", description="bearer tokens accepted, one a line; empty: FRUITMAP_TOKEN, or none"
    )
    # 0: the completer's worker slots already bound its work and its main client, a mapper, is
    # one peer that fans out; every local test and benchmark is one peer (127.0.0.1) too.
    max_calls_per_peer: int = Field(0, ge=0, description="calls at once per client; 0 = no limit")

    @model_validator(mode="after")
    def _tls_files_go_together(self):
        if bool(self.tls_cert) != bool(self.tls_key):
            raise ValueError("tls_cert and tls_key go together")
        if self.tls_client_ca and not self.tls_cert:
            raise ValueError("tls_client_ca (mutual TLS) needs tls_cert and tls_key")
        return self


class CompleterSettings(ServerSettings):
    section: ClassVar[str] = "completer"
    model_config = SettingsConfigDict(env_prefix="FRUITMAP_COMPLETER_", extra="forbid")

    port: int = Field(50051, ge=0, le=65535)
    # One completion a process: two in one process share its interpreter lock and were
    # measured slower than one (decision 028); scale with one worker process per core instead.
    max_concurrent_requests: int = Field(
        1, ge=1, description="completions run at once; more get RESOURCE_EXHAUSTED"
    )
    device: str = Field("cpu", description="torch device: cpu or cuda")
    # One torch thread: two per completion lose 3x beside a busy core, and two such workers
    # on two cores finish a tenth of what two one-thread workers do (decision 028).
    torch_threads: int = Field(1, ge=1, description="torch intra-op threads per completion")
    # In-range parameters can still ask for minutes of work (64 rotation hypotheses and 64
    # restarts of a 28 KB request took 82 s): past this a request ends and frees its slot.
    max_request_s: float = Field(
        60.0, gt=0, le=3600, description="wall time one completion may use (work budget)"
    )
    prior_files: list[str] = Field(
        default_factory=list, description="extra prior files to serve beside the shipped ones"
    )
    priors_dir: str = Field(
        "", description="folder whose *.pt prior files are served beside the shipped ones"
    )


class MapperSettings(ServerSettings):
    section: ClassVar[str] = "mapper"
    model_config = SettingsConfigDict(env_prefix="FRUITMAP_MAPPER_", extra="forbid")

    port: int = Field(50052, ge=0, le=65535)
    completers: list[str] = Field(
        default_factory=list,
        description="completer addresses HOST:PORT (or one dns:/// name); empty = in-process",
    )
    data_dir: str = Field("", description="where sessions are checkpointed; empty = nowhere")
    checkpoint_every_frames: int = Field(50, ge=1, description="frames between checkpoints")
    max_sessions: int = Field(64, ge=1, description="open sessions at most")
    completion_workers: int = Field(
        2, ge=1, le=256, description="completions in flight per session"
    )
    device: str = Field("cpu", description="torch device of the in-process completer")
    # The species the mapper knows beside the shipped ones (services/mapper/species_table.py):
    # the definitions the prior files of priors_dir carry (which the in-process completer also
    # serves), then those of species_definitions, which win.
    priors_dir: str = Field(
        "", description="folder of *.pt prior files whose species the mapper knows too"
    )
    species_definitions: list[str] = Field(
        default_factory=list,
        description="species definition files (YAML or JSON) the mapper knows too",
    )
    # How the mapper reaches its completer workers (fruitmap.rpc.client_security); no
    # FRUITMAP_TOKEN fallback: the tokens a mapper accepts are not the one it sends.
    completer_tls: bool = Field(False, description="TLS to the completers (system CAs)")
    completer_tls_ca: str = Field("", description="PEM CA the completers' certificates are from")
    completer_tls_client_cert: str = Field("", description="PEM certificate for mutual TLS")
    completer_tls_client_key: str = Field("", description="PEM key of completer_tls_client_cert")
    completer_tls_server_name: str = Field("", description="name the certificates must carry")
    completer_token_file: str = Field("", description="bearer token sent to the completers")
    completer_allow_insecure_token: bool = Field(
        False, description="send the token over plaintext to a non-local completer"
    )


class _YamlSection(PydanticBaseSettingsSource):
    """Reads one server's section of the YAML config file."""

    def __init__(self, settings_cls: type[BaseSettings], values: dict[str, Any]):
        super().__init__(settings_cls)
        self._values = values

    def get_field_value(self, field, field_name):  # unused: __call__ returns everything
        return self._values.get(field_name), field_name, False

    def __call__(self) -> dict[str, Any]:
        return dict(self._values)


def _read_yaml_section(path: Path, section: str) -> dict[str, Any]:
    try:
        content = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise InvalidArgumentError(f"config file {path}: {error}", reason="BAD_CONFIG") from None
    if not isinstance(content, dict):
        raise InvalidArgumentError(f"config file {path}: expected a mapping", reason="BAD_CONFIG")
    if section in content:
        content = content[section] or {}
    return {k: v for k, v in content.items() if k not in ("completer", "mapper")}


def load_settings(
    settings_cls: type[ServerSettings], config_file: str | None = None, **flags: Any
) -> ServerSettings:
    """Builds settings from (in rising precedence) defaults, config file, environment, flags."""
    file_values = _read_yaml_section(Path(config_file), settings_cls.section) if config_file else {}
    flag_values = {k: v for k, v in flags.items() if v is not None}

    class _Settings(settings_cls):
        @classmethod
        def settings_customise_sources(cls, settings_cls, init_settings, env_settings, **_):
            return (init_settings, env_settings, _YamlSection(settings_cls, file_values))

    try:
        settings = _Settings(**flag_values)
    except ValueError as error:
        raise InvalidArgumentError(f"invalid settings: {error}", reason="BAD_CONFIG") from None
    return settings_cls.model_validate(settings.model_dump())
