"""Which pixels of a segmenter's mask are the fruit's surface, before they enter its submap.

Masks are off by a pixel or two at their boundary, and a mask that spills over its fruit's
rim takes the depth of whatever lies there: a leaf in front, the wall behind, or the fruit in
front of a hidden one. Fused into the fruit's submap, those pixels grow surfaces that are not
the fruit (a pepper's submap reached 29 cm across on a synthetic row), and the tracker then
renders the junk instead of the fruit. So the submap gets the mask eroded by one pixel, and of
that only the depths within a band around the mask's median depth, which lies on the fruit.
The views sent to the completer keep the segmenter's mask as it was.
"""

from __future__ import annotations

import numpy as np

ERODE_PX = 1


def fruit_surface_pixels(mask: np.ndarray, depth_m: np.ndarray, band_m: float) -> np.ndarray:
    """(H, W) bool: mask pixels, eroded by ERODE_PX, with depth in median +- band_m."""
    import cv2

    core = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=ERODE_PX)
    core = core.astype(bool) & (depth_m > 0)
    if not core.any():
        return core
    median = float(np.median(depth_m[core]))
    return core & (np.abs(depth_m - median) <= band_m)
