"""RealSense D435-like sensor model: depth noise and dropouts, colour noise.

Depth is active stereo: a disparity error of sigma_d pixels gives an axial depth error
sigma_z = z^2 sigma_d / (f b) (Intel's depth-quality white paper, "RMS error" formula) with
the depth imager's focal length f (about 383 px at 640x480 on a D435) and baseline b = 50 mm;
sigma_d = 0.08 px gives 0.7 mm at 0.4 m, 1.0 mm at 0.5 m and 4.2 mm at 1 m. Measurements fail
  - outside the valid range (0.3-3 m here),
  - at grazing incidence (the projected pattern smears; surfaces beyond ~75 deg),
  - in the stereo shadow: background points left of a foreground edge that the right imager
    cannot see (the reference imager is the left one, so shadows fall to the left),
  - at depth discontinuities (mixed pixels are filtered out by the camera, with some chance),
  - and at random speckles.
`apply_depth_noise` is public so any module can make clean depth look like a D435's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthNoiseModel:
    focal_px: float = 383.0
    baseline_m: float = 0.050
    disparity_noise_px: float = 0.08
    min_depth_m: float = 0.3
    max_depth_m: float = 3.0
    # Dropout ramps from none at cos = grazing_cos_start to certain at cos = grazing_cos_end.
    grazing_cos_start: float = 0.26  # ~75 deg
    grazing_cos_end: float = 0.10  # ~84 deg
    edge_jump_m: float = 0.02
    edge_dropout_probability: float = 0.5
    speckle_probability: float = 0.002
    stereo_shadow: bool = True


D435 = DepthNoiseModel()


def axial_noise_std_m(depth_m: np.ndarray, model: DepthNoiseModel = D435) -> np.ndarray:
    """One-sigma axial depth error at each depth (quadratic in depth)."""
    depth_m = np.asarray(depth_m)
    return depth_m * depth_m * model.disparity_noise_px / (model.focal_px * model.baseline_m)


def stereo_shadow_mask(depth_m: np.ndarray, model: DepthNoiseModel = D435) -> np.ndarray:
    """Pixels that the second imager cannot see behind a nearer surface to their right.

    Pixel u with disparity d(u) = f b / z(u) appears at u - d(u) in the other image; it is hidden
    if some pixel u' > u lands at or past it: u' - d(u') <= u - d(u). With e = u - d that is
    min over u' > u of e(u') <= e(u): a reverse running minimum along each row.
    """
    valid = depth_m > 0
    fb = np.float32(model.focal_px * model.baseline_m)
    disparity = np.where(valid, fb / np.where(valid, depth_m, np.float32(1.0)), np.float32(0.0))
    columns = np.arange(depth_m.shape[1], dtype=np.float32)
    e = np.where(valid, columns[None, :] - disparity, np.inf)
    # Reverse running minimum of e, excluding the pixel itself.
    suffix_min = np.minimum.accumulate(e[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate(
        [suffix_min[:, 1:], np.full((len(e), 1), np.inf, dtype=e.dtype)], axis=1
    )
    return valid & (right_min < e - 0.5)


def depth_edge_mask(depth_m: np.ndarray, jump_m: float) -> np.ndarray:
    """Valid pixels with a 4-neighbour more than `jump_m` nearer or farther (mixed pixels)."""
    padded = np.pad(depth_m, 1, mode="edge")
    centre = padded[1:-1, 1:-1]
    edge = np.zeros(depth_m.shape, dtype=bool)
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        neighbour = padded[dy : dy + depth_m.shape[0], dx : dx + depth_m.shape[1]]
        edge |= np.abs(neighbour - centre) > jump_m
    return edge & (depth_m > 0)


def apply_depth_noise(
    depth_m: np.ndarray,
    rng: np.random.Generator,
    cos_incidence: np.ndarray | None = None,
    model: DepthNoiseModel = D435,
) -> np.ndarray:
    """A noisy, holey copy of true depth (H,W) in metres; 0 = no measurement, as a D435 gives."""
    depth = np.asarray(depth_m, dtype=np.float32)
    # One draw for all dropout decisions (grazing, edge, speckle): fewer passes over the image.
    uniforms = rng.random((3, *depth.shape), dtype=np.float32)
    # Out of range, which includes depth 0 (no surface) and anything non-finite.
    drop = ~((depth >= model.min_depth_m) & (depth <= model.max_depth_m))
    if cos_incidence is not None:
        ramp = (model.grazing_cos_start - np.asarray(cos_incidence, dtype=np.float32)) / np.float32(
            model.grazing_cos_start - model.grazing_cos_end
        )
        drop |= uniforms[0] < ramp
    if model.stereo_shadow:
        drop |= stereo_shadow_mask(depth, model)
    edges = depth_edge_mask(depth, model.edge_jump_m)
    drop |= edges & (uniforms[1] < model.edge_dropout_probability)
    drop |= uniforms[2] < model.speckle_probability
    sigma = axial_noise_std_m(depth, model).astype(np.float32)
    noisy = depth + rng.standard_normal(depth.shape, dtype=np.float32) * sigma
    return np.where(drop, np.float32(0.0), noisy)


def apply_color_noise(
    color: np.ndarray, rng: np.random.Generator, sigma: float = 2.5
) -> np.ndarray:
    """Sensor noise (Gaussian, `sigma` grey levels) and a per-frame exposure wobble on RGB8."""
    exposure = np.float32(rng.normal(1.0, 0.02))
    noise = rng.standard_normal(color.shape, dtype=np.float32)
    noise *= np.float32(sigma)
    noise += color
    noise *= exposure
    noise += np.float32(0.5)
    return np.clip(noise, 0, 255, out=noise).astype(np.uint8)
