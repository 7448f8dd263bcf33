"""A competing process for benchmarks: pure-Python busy loops, one core's worth each.

`with CpuBurner(processes):` runs them for as long as the block runs; afterwards
`iterations_per_s` says how much work they got done, so a benchmark's table shows that the
competition really ran (a fixed load, unlike whatever else a shared host is doing).
"""

from __future__ import annotations

import subprocess
import sys

from fruitmap.errors import UnavailableError

# The burner: counts a pure-Python loop's iterations until SIGTERM (or Ctrl-C), then prints
# "ITERATIONS SECONDS". It also stops once orphaned, so a killed benchmark leaves no CPU hog.
_BURNER_SOURCE = """
import os, signal, time
class Stop(Exception):
    pass
def stop(*_):
    raise Stop
signal.signal(signal.SIGTERM, stop)
parent, count, start = os.getppid(), 0, time.perf_counter()
try:
    print("ready", flush=True)
    while os.getppid() == parent:
        for _ in range(100_000):
            pass
        count += 100_000
except (Stop, KeyboardInterrupt):
    pass
print(count, time.perf_counter() - start, flush=True)
"""


class CpuBurner:
    """`processes` competing processes, one core's worth of pure-Python work each, for as long
    as the `with` block runs; `iterations_per_s` is their total rate once it has ended."""

    def __init__(self, processes: int = 1):
        self.processes = processes
        self.iterations_per_s: float | None = None
        self._popens: list[subprocess.Popen] = []

    @property
    def pids(self) -> list[int]:
        return [popen.pid for popen in self._popens]

    def __enter__(self) -> CpuBurner:
        try:
            for _ in range(self.processes):
                self._popens.append(
                    subprocess.Popen(
                        [sys.executable, "-c", _BURNER_SOURCE],
                        stdin=subprocess.DEVNULL,
                        stdout=subprocess.PIPE,
                        text=True,
                    )
                )
            # Wait until every loop runs, so the timed requests meet the whole competition.
            for popen in self._popens:
                if popen.stdout.readline().strip() != "ready":
                    raise UnavailableError("the CPU burner did not start", reason="NO_BURNER")
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *_exc) -> None:
        self.stop()

    def stop(self) -> None:
        """Ends every burner process (SIGTERM, SIGKILL after 10 s) and totals their rates; a
        process that could not report leaves `iterations_per_s` None."""
        rates = []
        for popen in self._popens:
            if popen.returncode is not None:
                continue  # already stopped
            popen.terminate()
            try:
                report, _ = popen.communicate(timeout=10.0)
            except subprocess.TimeoutExpired:
                popen.kill()
                popen.communicate()
                report = ""
            fields = report.split()
            if len(fields) == 2 and float(fields[1]) > 0:
                rates.append(int(fields[0]) / float(fields[1]))
        if rates and len(rates) == len(self._popens):
            self.iterations_per_s = float(sum(rates))
