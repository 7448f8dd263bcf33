"""What checking a frame's PNGs costs before OpenCV decodes them, against decoding them.

    .venv/bin/python studies/png_check_cost.py SEQUENCE_FOLDER [FRAMES]

Per image kind (colour, depth, instances) of the first FRAMES frames: median milliseconds of
fruitmap.rpc.png_structure.check_png with the inflate of the image data, without it (chunks,
CRCs, header), and of cv2.imdecode.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from fruitmap.rpc.png_structure import check_png
from fruitmap.sequence import COLOR_DIR, DEPTH_DIR, INSTANCES_DIR, frame_name


def median_ms(function, items) -> float:
    times = []
    for item in items:
        start = time.perf_counter()
        function(item)
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def main() -> None:
    folder = Path(sys.argv[1])
    frames = int(sys.argv[2]) if len(sys.argv) > 2 else 50
    cv2.setNumThreads(1)
    print("| image | kB | check with inflate ms | chunks and CRCs only ms | cv2.imdecode ms |")
    print("|---|---|---|---|---|")
    for sub in (COLOR_DIR, DEPTH_DIR, INSTANCES_DIR):
        data = [(folder / sub / (frame_name(i) + ".png")).read_bytes() for i in range(frames)]
        full = median_ms(lambda d: check_png(d, "image"), data)
        chunks = median_ms(lambda d: check_png(d, "image", image_data=False), data)
        decode = median_ms(
            lambda d: cv2.imdecode(np.frombuffer(d, np.uint8), cv2.IMREAD_UNCHANGED), data
        )
        size = statistics.median(len(d) for d in data) / 1e3
        print(f"| {sub} | {size:.0f} | {full:.2f} | {chunks:.2f} | {decode:.2f} |")


if __name__ == "__main__":
    main()
