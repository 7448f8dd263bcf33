"""Where the map's frozen fruits are completed: in this process, on remote workers, or nowhere.

All three take a CompletionInput and return a CompletionResult (or raise a fruitmap error), so
the completion queue does not care which it has. The factory `make_completer` is the only
place that reads where completers are.
"""

from __future__ import annotations

import threading
from typing import Protocol

from fruitmap.completer.types import CompletionInput, CompletionResult
from fruitmap.errors import FailedPreconditionError


class Completer(Protocol):
    def complete(self, inp: CompletionInput) -> CompletionResult: ...

    def close(self) -> None: ...


class InProcessCompleter:
    """The completer pipeline in this process (the embedded default); priors load on first use:
    the shipped ones, every *.pt of `priors_dir`, then `prior_files` (PriorStore.load)."""

    def __init__(
        self,
        *,
        device: str = "cpu",
        prior_files: tuple[str, ...] = (),
        priors_dir: str = "",
        definitions: tuple = (),
    ):
        self._device = device
        self._prior_files = tuple(prior_files)
        self._priors_dir = str(priors_dir or "")
        # The mapper's --species-definition files: they win over a prior's own definition.
        self._definitions = tuple(definitions)
        self._store = None
        self._lock = threading.Lock()

    def _prior(self, species: str):
        with self._lock:
            if self._store is None:
                from fruitmap.completer.prior_store import PriorStore

                self._store = PriorStore.load(
                    list(self._prior_files),
                    device=self._device,
                    priors_dir=self._priors_dir,
                    definitions=self._definitions,
                )
        return self._store.get(species)

    def complete(self, inp: CompletionInput) -> CompletionResult:
        from fruitmap.completer.pipeline import complete
        from fruitmap.completer.request_codec import input_from_request, request_from_input

        # Through the wire format and back, as a remote worker would take it: the same checks
        # and the same millimetre depth, so embedded and remote runs complete the same input.
        inp = input_from_request(request_from_input(inp))
        return complete(inp, self._prior(inp.species), device=self._device)

    def close(self) -> None:
        pass


class RemoteCompleter:
    """CompleterService workers behind one client (round robin over a list or a dns: name),
    reached with the TLS and token of `security` (default: plaintext, no token)."""

    def __init__(self, targets: str | list[str], *, timeout_s: float = 120.0, security=None):
        from fruitmap.clients.completer_client import CompleterClient

        self._client = CompleterClient(targets, timeout_s=timeout_s, security=security)

    @property
    def retry_stats(self):
        """The client's RetryStats (the mapper's metrics report its retries)."""
        return self._client.retry_stats

    def complete(self, inp: CompletionInput) -> CompletionResult:
        return self._client.complete(inp)

    def close(self) -> None:
        self._client.close()


class NoCompleter:
    """Frozen fruits stay frozen (benchmarks of ingest alone, or a map kept for later)."""

    def complete(self, inp: CompletionInput) -> CompletionResult:
        raise FailedPreconditionError("this map has no completer", reason="NO_COMPLETER")

    def close(self) -> None:
        pass


def make_completer(
    addresses: str | list[str] | None,
    *,
    device: str = "cpu",
    security=None,
    priors_dir: str = "",
    definitions: tuple = (),
) -> Completer:
    """Remote workers when addresses are given (reached with `security`, a ClientSecurity;
    they serve their own priors), else the in-process completer, which also serves the prior
    files of `priors_dir` with `definitions` (species definitions that win over a prior's own)."""
    if addresses:
        return RemoteCompleter(addresses, security=security)
    return InProcessCompleter(device=device, priors_dir=priors_dir, definitions=definitions)
