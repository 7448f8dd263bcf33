"""The memory one CompleteRequest may cost a worker, estimated before its images are decoded.

A completion's working memory grows with the pixels of its views (decoded and converted to
metres, all kept), with the pixels of its largest view (the view-consistency test's window
filters, one view at a time) and with its points (float64 copies, voxel keys, the 3 mm
average). The estimate prices the three at the costs measured by
`studies/request_memory_probe.py` (docs/operations.md, "Work budget"), and the codec refuses a
request whose estimate passes MAX_REQUEST_MEMORY_BYTES with INVALID_ARGUMENT, reason
REQUEST_TOO_LARGE: the same request would not fit again, and nothing has been decoded for it.
Each limit alone (64 Mi pixels, the points of a 64 MiB message) stays below the bound; a
request near both would not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fruitmap.errors import InvalidArgumentError
from fruitmap.rpc import arrays

MiB = 1024 * 1024
# Peak resident memory above the worker's idle one, per pixel of all depth and mask images,
# per pixel of the largest view's two, and per point: rounded up from the probe's 1 and 2
# views of 4096 x 4096 (320 and 520 MiB, priced 352 and 576) and 5M points (660 MiB, priced
# 715); 32 views of 1024 x 1024 peak lower (253 MiB) than they are priced (456 MiB).
BYTES_PER_PIXEL = 7
BYTES_PER_LARGEST_VIEW_PIXEL = 4
BYTES_PER_POINT = 150
# Estimated working memory of one request at most. A worker with `max_concurrent_requests`
# slots needs this much per slot above its idle memory.
MAX_REQUEST_MEMORY_BYTES = 1024 * MiB


@dataclass(frozen=True)
class MemoryEstimate:
    pixels: int  # of all depth and mask images
    largest_view_pixels: int  # of the depth and mask of the largest view
    points: int

    @property
    def bytes(self) -> int:
        return (
            self.pixels * BYTES_PER_PIXEL
            + self.largest_view_pixels * BYTES_PER_LARGEST_VIEW_PIXEL
            + self.points * BYTES_PER_POINT
        )


def view_pixels(request) -> list[int]:
    """Pixels of each view's depth and mask images, from their headers (nothing decoded)."""
    return [
        sum(
            math.prod(arrays.image_size_from_proto(getattr(view, image), f"views[{i}].{image}"))
            for image in ("depth", "mask")
        )
        for i, view in enumerate(request.views)
    ]


def estimate_from_request(request, points: int | None = None) -> MemoryEstimate:
    """The estimate of `request`; `points` (the decoded count) or the points' declared rows."""
    if points is None:
        shape = list(request.points.shape)
        points = shape[0] if shape else 0
    pixels = view_pixels(request)
    return MemoryEstimate(sum(pixels), max(pixels, default=0), points)


def check(estimate: MemoryEstimate) -> None:
    """Raises REQUEST_TOO_LARGE when `estimate` passes MAX_REQUEST_MEMORY_BYTES."""
    if estimate.bytes > MAX_REQUEST_MEMORY_BYTES:
        raise InvalidArgumentError(
            f"request: {estimate.pixels} pixels and {estimate.points} points would take about "
            f"{estimate.bytes / MiB:.0f} MiB to complete ({BYTES_PER_PIXEL} bytes a pixel, "
            f"{BYTES_PER_LARGEST_VIEW_PIXEL} more for the largest view's, {BYTES_PER_POINT} a "
            f"point), more than the {MAX_REQUEST_MEMORY_BYTES / MiB:.0f} MiB "
            "a request may use; send fewer or smaller views, or fewer points (a 3 mm submap of "
            "one fruit holds a few thousand)",
            reason="REQUEST_TOO_LARGE",
            metadata={
                "field": "views",
                "estimate_bytes": str(estimate.bytes),
                "limit_bytes": str(MAX_REQUEST_MEMORY_BYTES),
            },
        )
