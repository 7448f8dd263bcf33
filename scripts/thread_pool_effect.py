"""Measures how a gRPC handler thread's torch use slows completions in the same process.

Usage: .venv/bin/python scripts/thread_pool_effect.py [--count 6] [--threads 2]

Completes the first `--count` sweet-pepper bench cases in the main thread (median wall time),
then again after an in-process completer server has served them from its handler threads, and
prints both, with the gRPC times. Torch keeps an intra-op thread pool per calling thread, so two
threads that run the decoder give two pools competing for the same cores.
"""

from __future__ import annotations

import argparse
import statistics
import time


def main() -> None:
    import torch

    from fruitmap.clients.completer_client import CompleterClient
    from fruitmap.completer.pipeline import complete
    from fruitmap.completer.prior_store import PriorStore
    from fruitmap.completer.request_codec import input_from_request, request_from_input
    from fruitmap.completer.server import build_completer_server
    from fruitmap.config import CompleterSettings
    from fruitmap.evaluation.partial_fruit_cases import partial_fruit_cases
    from fruitmap.priors.prior import load_prior

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=6)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    prior = load_prior("sweet_pepper")
    cases = partial_fruit_cases("sweet_pepper", 20)[: args.count]
    inputs = [input_from_request(request_from_input(case.inp)) for case in cases]

    def median_s(run) -> float:
        times = []
        for inp in inputs:
            started = time.perf_counter()
            run(inp)
            times.append(time.perf_counter() - started)
        return statistics.median(times)

    complete(inputs[0], prior)  # warm-up
    print(f"main thread only:            {median_s(lambda i: complete(i, prior)):.3f} s")
    settings = CompleterSettings(host="127.0.0.1", port=0, torch_threads=args.threads)
    server, _ = build_completer_server(settings, PriorStore({"sweet_pepper": prior}))
    client = CompleterClient(f"127.0.0.1:{server.port}")
    try:
        print(f"gRPC, server in-process:     {median_s(client.complete):.3f} s")
        print(f"main thread after gRPC:      {median_s(lambda i: complete(i, prior)):.3f} s")
    finally:
        client.close()
        server.stop(0)


if __name__ == "__main__":
    main()
