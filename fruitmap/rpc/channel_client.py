"""What every fruitmap client has: one gRPC channel to its target, message limits, closing."""

from __future__ import annotations

from fruitmap.rpc.client_security import ClientSecurity

MiB = 1024 * 1024


class ChannelClient:
    """Opens `target` with send and receive limits of `max_message_mib` (the servers' default
    is 64 MiB too) plus `options`, with the TLS and token of `security` (default:
    plaintext, no token); a context manager that closes the channel."""

    def __init__(
        self,
        target: str,
        *,
        max_message_mib: float = 64.0,
        options=(),
        security: ClientSecurity | None = None,
    ):
        limit = int(max_message_mib * MiB)
        self.target = target
        self.security = security or ClientSecurity()
        self._channel = self.security.open_channel(
            target,
            options=[
                ("grpc.max_receive_message_length", limit),
                ("grpc.max_send_message_length", limit),
                *options,
            ],
        )

    def close(self) -> None:
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
