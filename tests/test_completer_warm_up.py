"""The worker's warm-up decodes only on the completion thread, never on the caller's.

One torch parallel op on a process's main thread made completions on another thread twice as
slow (docs/decisions/020-completion-threads.md), so the warm-up (mean-shape mesh
included) must run entirely where the completions run.
"""

from __future__ import annotations

import dataclasses
import threading
from concurrent.futures import ThreadPoolExecutor

import pytest
from completer_fixtures import SPECIES, train_tiny_prior

from fruitmap.completer.prior_store import PriorStore
from fruitmap.completer.warm_up import warm_up

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


class ThreadRecordingDecoder:
    """Wraps a decoder and records the thread of every SDF evaluation."""

    def __init__(self, decoder):
        self._decoder = decoder
        self.threads: list[threading.Thread] = []

    def __call__(self, *args, **kwargs):
        self.threads.append(threading.current_thread())
        return self._decoder(*args, **kwargs)

    def __getattr__(self, name):
        attribute = getattr(self._decoder, name)
        if callable(attribute) and "sdf" in name:

            def recorded(*args, **kwargs):
                self.threads.append(threading.current_thread())
                return attribute(*args, **kwargs)

            return recorded
        return attribute


def test_warm_up_decodes_only_on_the_run_thread(tmp_path):
    prior = train_tiny_prior(tmp_path / "strawberry.pt")
    decoder = ThreadRecordingDecoder(prior.decoder)
    store = PriorStore({SPECIES: dataclasses.replace(prior, decoder=decoder)})
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="completion") as pool:

        def run(fn, *args, **kwargs):
            return pool.submit(fn, *args, **kwargs).result()

        warm_up(store, run=run)
    assert decoder.threads, "the warm-up decoded nothing"
    names = {thread.name for thread in decoder.threads}
    assert threading.current_thread() not in decoder.threads, names
    assert all(name.startswith("completion") for name in names), names
