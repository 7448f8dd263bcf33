"""How much of a completed mesh the views rule out, against how much of the fruit's own points
they rule out (decision 016).

Both use the point clean-up's test (view_consistency.contradicted_points): a view contradicts
a 3D point when it measured depth more than 1 cm behind it (its rays passed through it), or saw
it but not as fruit; occluded points and points outside the view's crop get no vote.

- points contradicted fraction: the share of the submap's points (at submap density, before the
  clean-up) that the views contradict. The points are where the views saw the fruit, so this is
  how far the views disagree with each other: leaf pixels in dilated masks, and far more when
  the camera poses are off.
- contradicted fraction: the same share of the completed mesh's vertices.

A mesh the prior could not bend to the fruit (a shape outside its species) spills into space
the views saw empty, so its contradicted fraction exceeds the points' one; pose errors raise
both alike. The excess, not the mesh's fraction alone, is what the pipeline checks.
"""

from __future__ import annotations

import numpy as np

from fruitmap.completer.types import ViewObservation
from fruitmap.completer.view_consistency import contradicted_points


def contradicted_fraction(points_world: np.ndarray, views: list[ViewObservation]) -> float:
    """Fraction of `points_world` (N, 3), e.g. mesh vertices, that at least one of `views`
    contradicts (0 without views or points: nothing to contradict)."""
    if len(points_world) == 0 or not views:
        return 0.0
    contradicted = contradicted_points(np.asarray(points_world, dtype=np.float64), views)
    return float(np.mean(contradicted))
