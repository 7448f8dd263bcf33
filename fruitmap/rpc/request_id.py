"""The request id of the call being served: read from metadata, cleaned, kept in a ContextVar.

A client sends `fruitmap-request-id` with every call (the same id across its retries); the
server's interceptor (fruitmap.rpc.observing) takes it, or makes one when it is absent, echoes it
in the response's initial metadata, and sets it here for the handler's thread, so every log line
written while the call is served can name it (fruitmap.log_format).
"""

from __future__ import annotations

import contextvars
import uuid

METADATA_KEY = "fruitmap-request-id"
# The same bound as any other value a status echoes (fruitmap.rpc.status.MAX_METADATA_CHARS).
MAX_CHARS = 200

_current: contextvars.ContextVar[str | None] = contextvars.ContextVar(
    "fruitmap_request_id", default=None
)


def new_request_id() -> str:
    return uuid.uuid4().hex


def clean(value: str | bytes | None) -> str:
    """`value` as a request id fit to log and echo: printable ASCII only, at most MAX_CHARS
    characters; a new id when nothing printable is left."""
    if isinstance(value, bytes):
        value = value.decode("ascii", errors="ignore")
    text = "".join(c for c in (value or "") if " " < c <= "~")[:MAX_CHARS]
    return text or new_request_id()


def from_metadata(metadata) -> str:
    """The cleaned request id of a call's invocation metadata (a new one when absent)."""
    for key, value in metadata or ():
        if key == METADATA_KEY:
            return clean(value)
    return new_request_id()


def current() -> str | None:
    """The id of the request this thread serves, or None outside a request."""
    return _current.get()


def context_with(request_id: str) -> contextvars.Context:
    """A copy of the current context in which `current()` is `request_id` (run code with
    `.run(...)`: a generator's steps can run in it one by one, from any thread)."""
    context = contextvars.copy_context()
    context.run(_current.set, request_id)
    return context


def metadata(request_id: str) -> tuple[tuple[str, str], ...]:
    """The call metadata that sends `request_id`, cleaned (gRPC refuses a metadata value that
    is not printable ASCII before the call leaves the client)."""
    return ((METADATA_KEY, clean(request_id)),)
