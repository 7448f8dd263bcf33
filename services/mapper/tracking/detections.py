"""The segmenter's instances of one frame as detections: mask, box, size and species per label."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fruitmap.errors import InvalidArgumentError


# eq=False: the generated __eq__ would compare the mask arrays (ambiguous truth value).
@dataclass(frozen=True, eq=False)
class Detection:
    """One instance of one frame; its label means nothing in another frame."""

    label: int  # the segmenter's label in this frame
    species: str
    mask: np.ndarray  # (H, W) bool, full frame
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 (x1, y1 exclusive) of the mask
    pixels: int  # mask pixel count


def detections_in_frame(instances: np.ndarray, species_of_label: dict[int, str]) -> list[Detection]:
    """One Detection per label of `instances` (0 = none) that `species_of_label` names, by label.

    Labels without a species are skipped: the caller validates them beforehand.
    """
    instances = np.asarray(instances)
    if instances.ndim != 2 or not np.issubdtype(instances.dtype, np.integer):
        raise InvalidArgumentError(
            f"instances must be an (H, W) integer image, got {instances.dtype} {instances.shape}",
            reason="BAD_INSTANCES",
        )
    height, width = instances.shape
    # One pass over the image: the labelled pixels, grouped by label with a stable sort, so
    # each group's flat indices stay ascending (its first and last give the rows' range).
    # A 640x480 frame with 6 fruits: 1.4 ms, against 6.0 ms for one image comparison per label.
    flat = instances.ravel()
    labelled = np.flatnonzero(flat)
    if len(labelled) == 0:
        return []
    labels = flat[labelled]
    order = np.argsort(labels, kind="stable")
    labelled, labels = labelled[order], labels[order]
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    ends = np.r_[starts[1:], len(labels)]
    columns = labelled % width
    column_min = np.minimum.reduceat(columns, starts)
    column_max = np.maximum.reduceat(columns, starts)

    detections = []
    for i, (start, end) in enumerate(zip(starts, ends, strict=True)):
        label = int(labels[start])
        species = species_of_label.get(label)
        if species is None:
            continue
        mask = np.zeros(height * width, dtype=bool)
        mask[labelled[start:end]] = True
        box = (
            int(column_min[i]),
            int(labelled[start] // width),
            int(column_max[i]) + 1,
            int(labelled[end - 1] // width) + 1,
        )
        detections.append(
            Detection(
                label=label,
                species=species,
                mask=mask.reshape(height, width),
                box=box,
                pixels=int(end - start),
            )
        )
    return detections
