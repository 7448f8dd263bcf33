"""Measure the resident memory one CompleteRequest costs a worker (docs/operations.md, "Work
budget"; the estimate it calibrates: services/completer/request_memory.py).

Usage: .venv/bin/python studies/request_memory_probe.py [CASE ...]

Each case runs in a fresh subprocess: it loads the shipped sweet-pepper prior, reads the
serialised request, resets the peak RSS (/proc/self/clear_refs), then parses, validates and
decodes the request and completes it (3 LM iterations) as the servicer does. It prints one
markdown row: the request's bytes, pixels and points, its estimate, the RSS before and the
peak (VmHWM) above it. The views are analytic crops of a 4 cm sphere 0.3 m away, uint16 PNG.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

# name: (views, crop side in pixels, points)
CASES = {
    "small": (2, 64, 3000),
    "1 view of 4096^2": (1, 4096, 3000),
    "16 views of 1024^2": (16, 1024, 3000),
    "32 views of 1024^2 (all pixels allowed)": (32, 1024, 3000),
    "2 views of 4096^2 (all pixels allowed)": (2, 4096, 3000),
    "5M points": (2, 64, 5_000_000),
}

_CHILD = """
import sys, time
from pathlib import Path
from fruitmap.completer.prior_store import PriorStore
prior = PriorStore.load([]).get("sweet_pepper")
data = Path(sys.argv[1]).read_bytes()

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) / 1024

from fruitmap.completer.pipeline import complete
from fruitmap.completer.request_codec import input_from_request
from fruitmap.completer.request_memory import estimate_from_request
from fruitmap.v1 import completer_pb2
open("/proc/self/clear_refs", "w").write("5")
before = status("VmRSS")
start = time.perf_counter()
request = completer_pb2.CompleteRequest.FromString(data)
estimate = estimate_from_request(request)
inp = input_from_request(request)
complete(inp, prior)
seconds = time.perf_counter() - start
print(f"{estimate.pixels} | {estimate.points} | {estimate.bytes / 2**20:.0f} | "
      f"{before:.0f} | {status('VmHWM') - before:.0f} | {seconds:.1f} |")
"""


def _request_bytes(views: int, size: int, points: int) -> bytes:
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from completer_support import sphere_view

    from fruitmap.completer.request_codec import request_from_input
    from fruitmap.completer.types import CompletionInput, CompletionParams
    from fruitmap.geometry.camera import look_at

    centre, radius = np.array([0.0, 0.0, 1.0]), 0.04
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(2 * points, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    directions = directions[directions[:, 1] < 0][:points]  # the side facing the cameras
    angles = np.linspace(-0.6, 0.6, views)
    eyes = [centre + 0.3 * np.array([np.sin(a), -np.cos(a), 0.0]) for a in angles]
    # The sphere fills about half of each crop.
    focal = 0.5 * size * 0.3 / (2 * radius)
    inp = CompletionInput(
        species="sweet_pepper",
        points_world=centre + radius * directions,
        views=[sphere_view(look_at(eye, centre), centre, radius, size, focal) for eye in eyes],
        params=CompletionParams(max_iterations=3),
    )
    return request_from_input(inp).SerializeToString()


def main(names: list[str]) -> None:
    print(
        "| request | MiB on the wire | pixels | points | estimate MiB | RSS before MiB "
        "| peak above it MiB | seconds |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in names or CASES:
        data = _request_bytes(*CASES[name])
        with tempfile.NamedTemporaryFile(suffix=".bin") as file:
            file.write(data)
            file.flush()
            row = (
                subprocess.run(
                    [sys.executable, "-c", _CHILD, file.name],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                .stdout.strip()
                .splitlines()[-1]
            )
        print(f"| {name} | {len(data) / 2**20:.1f} | {row}")


if __name__ == "__main__":
    main(sys.argv[1:])
