"""One small real completion per prior before a worker says SERVING.

The first completion in a fresh process pays for lazy imports, torch's thread pool and the
allocator's growth: measured 7.3 s against 1.7 s warm. Warming up before health turns SERVING
moves that cost out of the first client's request.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from fruitmap.completer.pipeline import complete
from fruitmap.completer.types import CompletionInput, CompletionParams
from fruitmap.evaluation.metrics import sample_surface
from fruitmap.priors.meshing import mesh_from_latent

_log = logging.getLogger(__name__)


def warm_up(prior_store, run=None, device: str = "cpu") -> None:
    """Completes each prior's own mean shape from 500 surface points (a few iterations).

    `run(complete, inp, prior, device=...)` executes it (the servicer's completion threads);
    default: this thread.
    """
    run = run or (lambda fn, *args, **kwargs: fn(*args, **kwargs))
    for prior in prior_store.all():
        start = time.perf_counter()
        # All of it, the mean-shape mesh included, on the thread that `run` uses: one torch
        # parallel op on the main thread made later completions on another thread twice as
        # slow (docs/decisions/020-completion-threads.md).
        run(_warm_up_prior, prior, device=device)
        _log.info("warm-up %s: %.2f s", prior.species, time.perf_counter() - start)


def _warm_up_prior(prior, device: str = "cpu") -> None:
    mean_shape = mesh_from_latent(prior, prior.latent_mean, prior.radius_bound_m / 10)
    in_front_of_camera = np.array([0.0, 0.0, 1.0])
    points = sample_surface(mean_shape, 500, np.random.default_rng(0)) + in_front_of_camera
    params = CompletionParams(max_iterations=3)
    complete(CompletionInput(prior.species, points, [], params), prior, device=device)
