"""Measure what the CompleteRequest limits guard against (docs/api.md, "Limits").

Usage: .venv/bin/python studies/request_limits_probe.py [--skip-raw-100k]

Supports decision 021 (docs/decisions/021-request-limits.md).

Each probe runs in a fresh subprocess so that its peak resident memory is its own:
- the DBSCAN clean-up on N raw points of a 4 cm sphere (0.2 mm apart at 200k), without and with
  the 3 mm voxel average that the completer now applies first;
- decoding a PNG of zeros that declares 20000 x 20000 uint16 pixels;
- meshing the sweet-pepper mean shape at 2, 1 and 0.5 mm.
Prints one markdown row per probe: seconds and peak RSS in MB.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

_COMMON = """
import resource, time
import numpy as np
def sphere(n):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(n, 3)); d /= np.linalg.norm(d, axis=1, keepdims=True)
    return 0.04 * d + rng.normal(scale=0.001, size=(n, 3)) + [0.3, 1.0, 1.2]
def report(label, seconds):
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024
    print(f"| {label} | {seconds:.2f} | {peak} |")
"""

_PROBES = {
    "cluster_raw": """
from fruitmap.completer.initialisation import largest_cluster
p = sphere({n}); t = time.perf_counter(); largest_cluster(p)
report("clean-up of {n} raw points", time.perf_counter() - t)
""",
    "cluster_averaged": """
from fruitmap.completer.initialisation import at_submap_density, largest_cluster
p = sphere({n}); t = time.perf_counter()
q = at_submap_density(p, np.random.default_rng(0)); largest_cluster(q)
report(f"3 mm average + clean-up of {n} raw points ({{len(q)}} kept)", time.perf_counter() - t)
""",
    "png": """
import cv2
ok, buffer = cv2.imencode(".png", np.zeros((20000, 20000), np.uint16),
                          [cv2.IMWRITE_PNG_COMPRESSION, 9])
size_mb = len(buffer) / 1e6
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024
t = time.perf_counter(); cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
report(f"decode a {{size_mb:.2f}} MB PNG of 20000 x 20000 zeros (peak before: {{base}} MB)",
       time.perf_counter() - t)
""",
    "mesh": """
import torch
torch.set_num_threads(2)
from fruitmap.completer.meshing import mesh_from_sdf
from fruitmap.priors.prior import load_prior
prior = load_prior("sweet_pepper"); t = time.perf_counter()
mesh = mesh_from_sdf(prior.decoder, prior.latent_mean, radius_m=prior.radius_bound_m,
                     clamp_m=prior.clamp_distance_m, resolution_m={n})
report(f"mesh the mean pepper at {n} m ({{len(mesh.faces)}} faces)", time.perf_counter() - t)
""",
}


def _run(probe: str, n) -> None:
    code = _COMMON + _PROBES[probe].format(n=n)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if done.returncode == 0:
        print(done.stdout.strip(), flush=True)
    else:
        print(f"| {probe} {n} | failed: exit {done.returncode} | - |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-raw-100k", action="store_true", help="(5 GB, ~25 s)")
    args = parser.parse_args()
    print("| probe | seconds | peak RSS (MB) |\n|---|---|---|")
    for n in (20_000, 50_000) + (() if args.skip_raw_100k else (100_000,)):
        _run("cluster_raw", n)
    for n in (100_000, 1_000_000):
        _run("cluster_averaged", n)
    _run("png", 0)
    for resolution in (0.002, 0.001, 0.0005):
        _run("mesh", resolution)


if __name__ == "__main__":
    main()
