"""Bearer tokens: the set a server accepts, and the one a client sends.

A token file holds one token per line (blank lines and `#` comments ignored), so a rotation is:
add the new token, move the clients to it, remove the old one. A server re-reads its file when
the file changes (a Kubernetes Secret volume is updated in place), keeping the tokens it had if
the new content is unusable. A client sends the first token of its file. Tokens are compared in
constant time and never appear in a log line, a status message or a repr.
"""

from __future__ import annotations

import hmac
import logging
import os
import threading
from pathlib import Path

from fruitmap.errors import InvalidArgumentError

_log = logging.getLogger(__name__)

TOKEN_ENV = "FRUITMAP_TOKEN"
# A token shorter than this is a password someone typed, not a generated secret (e.g.
# `openssl rand -hex 32` gives 64 characters).
MIN_TOKEN_CHARS = 16


def parse_tokens(text: str, where: str) -> list[str]:
    """The tokens of a token file's (or FRUITMAP_TOKEN's) content; `where` names it in errors."""
    tokens = []
    for line in text.splitlines():
        token = line.strip()
        if not token or token.startswith("#"):
            continue
        if len(token) < MIN_TOKEN_CHARS or not token.isascii() or any(c.isspace() for c in token):
            raise InvalidArgumentError(
                f"{where}: a token must be at least {MIN_TOKEN_CHARS} ASCII characters without "
                "spaces (the token itself is not shown)",
                reason="BAD_TOKEN",
            )
        tokens.append(token)
    if not tokens:
        raise InvalidArgumentError(f"{where}: holds no token", reason="BAD_TOKEN")
    return tokens


def read_token_file(path: str | Path) -> list[str]:
    """The tokens of the file at `path` (InvalidArgumentError BAD_TOKEN_FILE if unreadable)."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise InvalidArgumentError(
            f"token file {path}: {type(error).__name__}: {getattr(error, 'strerror', '')}",
            reason="BAD_TOKEN_FILE",
        ) from None
    return parse_tokens(text, f"token file {path}")


def client_token(token_file: str | None, env: dict[str, str] | None = None) -> str | None:
    """The token a client sends: the first of `token_file`, else FRUITMAP_TOKEN of `env`
    (None: the process environment; {}: none), else None."""
    if token_file:
        return read_token_file(token_file)[0]
    value = (os.environ if env is None else env).get(TOKEN_ENV, "")
    return parse_tokens(value, TOKEN_ENV)[0] if value.strip() else None


class TokenSet:
    """The bearer tokens a server accepts, from a token file (re-read when it changes) or
    given (FRUITMAP_TOKEN: one token, or several on separate lines)."""

    def __init__(self, tokens: list[str], path: str | Path | None = None):
        self._tokens = [token.encode() for token in tokens]
        self._path = Path(path) if path is not None else None
        self._stamp = self._file_stamp()
        self._lock = threading.Lock()

    @classmethod
    def from_file(cls, path: str | Path) -> TokenSet:
        return cls(read_token_file(path), path)

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None) -> TokenSet | None:
        """The tokens of FRUITMAP_TOKEN in `env` (default: the process environment), or None."""
        value = (os.environ if env is None else env).get(TOKEN_ENV, "")
        return cls(parse_tokens(value, TOKEN_ENV)) if value.strip() else None

    def __len__(self) -> int:
        return len(self._tokens)

    def __repr__(self) -> str:
        source = f"file {self._path}" if self._path else TOKEN_ENV
        return f"TokenSet({len(self._tokens)} tokens from {source})"

    def accepts(self, token: str) -> bool:
        """Whether `token` is one of the set. Every token is compared, in constant time, so
        the answer's timing says nothing about how close a guess was or which token matched."""
        self._reload_if_changed()
        candidate = token.encode("utf-8", errors="replace")
        matches = [hmac.compare_digest(candidate, known) for known in self._tokens]
        return any(matches)

    def _file_stamp(self) -> tuple[int, int] | None:
        if self._path is None:
            return None
        try:
            status = self._path.stat()
        except OSError:
            return None
        return (status.st_mtime_ns, status.st_size)

    def _reload_if_changed(self) -> None:
        if self._path is None:
            return
        stamp = self._file_stamp()
        if stamp is None or stamp == self._stamp:
            return
        with self._lock:
            if stamp == self._stamp:
                return
            self._stamp = stamp
            try:
                tokens = read_token_file(self._path)
            except InvalidArgumentError as error:
                # Refusing every client over a half-written file would be an outage.
                _log.warning("%s; still accepting the %d tokens read before", error, len(self))
                return
            self._tokens = [t.encode() for t in tokens]
            _log.info("token file %s changed: %d tokens accepted", self._path, len(tokens))
