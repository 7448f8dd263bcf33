"""How the servers write their logs: text for people, or one JSON object per line for machines.

Both formats name the request a line was written for (fruitmap.rpc.request_id), when there is
one. JSON lines have the fields time (UTC, ISO 8601), level, logger, message, request_id (only
inside a request), and exception (a traceback, when there is one).
"""

from __future__ import annotations

import json
import logging
from datetime import UTC, datetime

from fruitmap.rpc import request_id

FORMATS = ("text", "json")
TEXT_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


class RequestIdFilter(logging.Filter):
    """Puts the current request id on each record (`record.request_id`, None outside one)
    while the record is still in the thread that wrote it."""

    def filter(self, record: logging.LogRecord) -> bool:
        if getattr(record, "request_id", None) is None:
            record.request_id = request_id.current()
        return True


class TextFormatter(logging.Formatter):
    """The plain format, with ` [request_id=...]` on lines written inside a request."""

    def __init__(self):
        super().__init__(TEXT_FORMAT)

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        rid = getattr(record, "request_id", None)
        return text if rid is None else f"{text} [request_id={rid}]"


class JsonFormatter(logging.Formatter):
    """One JSON object per record, on one line (newlines inside are escaped by json)."""

    def format(self, record: logging.LogRecord) -> str:
        entry = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
        }
        rid = getattr(record, "request_id", None) or request_id.current()
        if rid is not None:
            entry["request_id"] = rid
        if record.exc_info:
            entry["exception"] = self.formatException(record.exc_info)
        return json.dumps(entry, ensure_ascii=True, default=str)


def make_handler(log_format: str = "text", stream=None) -> logging.Handler:
    """A stream handler (stderr by default) writing `log_format` with request ids."""
    if log_format not in FORMATS:
        raise ValueError(f"log format {log_format!r}: one of {', '.join(FORMATS)}")
    handler = logging.StreamHandler(stream)
    handler.addFilter(RequestIdFilter())
    handler.setFormatter(JsonFormatter() if log_format == "json" else TextFormatter())
    return handler


def configure_logging(level: str = "INFO", log_format: str = "text") -> None:
    """The root logger writes `log_format` at `level` to stderr, instead of the plain stream
    handlers it had (logging.basicConfig's); other handlers (a test's capture) stay."""
    root = logging.getLogger()
    for old in [h for h in root.handlers if type(h) is logging.StreamHandler]:
        root.removeHandler(old)
    root.addHandler(make_handler(log_format))
    root.setLevel(level)
