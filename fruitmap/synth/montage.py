"""A picture of a sequence: rows of frames, each as RGB | depth | instance labels.

Depth is colour-mapped over 0.3-1.6 m (red near, blue far, black = no measurement); instance
labels get colours from the label, so the same per-frame label has the same colour in every
frame (which, since labels are per frame, says nothing about fruit identity).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fruitmap.errors import InvalidArgumentError
from fruitmap.sequence import Sequence

DEPTH_RANGE_M = (0.3, 1.6)


def depth_image(depth_m: np.ndarray) -> np.ndarray:
    """RGB8 colour map of a depth image; pixels without depth are black."""
    import cv2

    lo, hi = DEPTH_RANGE_M
    scaled = np.clip((depth_m - lo) / (hi - lo), 0.0, 1.0)
    coloured = cv2.applyColorMap((255 * (1.0 - scaled)).astype(np.uint8), cv2.COLORMAP_TURBO)
    coloured = cv2.cvtColor(coloured, cv2.COLOR_BGR2RGB)
    coloured[depth_m <= 0] = 0
    return coloured


def instance_image(labels: np.ndarray, color: np.ndarray) -> np.ndarray:
    """Instance labels as coloured masks over a dimmed grey copy of the RGB frame."""
    grey = (color.mean(axis=2, keepdims=True) * 0.35).astype(np.uint8).repeat(3, axis=2)
    palette = np.random.default_rng(7).integers(60, 256, size=(int(labels.max()) + 1, 3))
    out = grey.copy()
    mask = labels > 0
    out[mask] = palette[labels[mask]].astype(np.uint8)
    return out


def write_montage(seq: Sequence, out: str | Path, n_frames: int = 3, scale: float = 1.0) -> None:
    """Write `n_frames` evenly spaced frames as RGB | depth | instances rows, resized by `scale`."""
    import cv2

    if n_frames < 1:
        raise InvalidArgumentError("--frames must be >= 1", reason="BAD_ARG")
    if not 0.05 <= scale <= 1.0:
        raise InvalidArgumentError("--scale must be in [0.05, 1]", reason="BAD_ARG")
    indices = np.unique(np.linspace(0, len(seq) - 1, n_frames).round().astype(int))
    rows = []
    for index in indices:
        frame = seq[int(index)]
        gap = np.full((frame.color.shape[0], 6, 3), 255, np.uint8)
        rows.append(
            np.concatenate(
                [frame.color, gap, depth_image(frame.depth_m), gap,
                 instance_image(frame.instances, frame.color)], axis=1,
            )
        )  # fmt: skip
        rows.append(np.full((6, rows[-1].shape[1], 3), 255, np.uint8))
    image = np.concatenate(rows[:-1], axis=0)
    if scale != 1.0:
        size = (round(image.shape[1] * scale), round(image.shape[0] * scale))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise InvalidArgumentError(f"could not write {out}", reason="IO_ERROR")
