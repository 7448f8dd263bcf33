"""Embedded ingest with 1 or 2 threads decoding frames ahead, alternating in one run.

    .venv/bin/python studies/mapper_decode_threads.py SEQUENCE_FOLDER [REPEATS]

Prints frames per second of each run and the median per thread count (the mapper of
`fruitmap bench mapper`, no completer; decoding 3 ahead of integration either way).
"""

from __future__ import annotations

import statistics
import sys
import time

from fruitmap.mapper.mapper import Mapper
from fruitmap.mapper.pipeline import read_frames
from fruitmap.sequence import Sequence


def ingest_fps(sequence: Sequence, threads: int) -> float:
    mapper = Mapper()
    start = time.perf_counter()
    for frame, _ in read_frames(sequence, threads=threads):
        mapper.integrate(frame)
    return len(sequence) / (time.perf_counter() - start)


def main() -> None:
    sequence = Sequence(sys.argv[1])
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    fps: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(repeats):
        for threads in fps:
            fps[threads].append(ingest_fps(sequence, threads))
            print(f"{threads} decode threads: {fps[threads][-1]:.1f} fps", flush=True)
    for threads, values in fps.items():
        print(f"median, {threads} decode threads: {statistics.median(values):.1f} fps")


if __name__ == "__main__":
    main()
