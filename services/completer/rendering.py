"""Occlusion-aware differentiable SDF rendering: depth term L_d and mask term L_m (paper III-B).

Each sampled pixel casts a ray with N samples at z-depths d_1..d_N (uniform, step dd) plus a
termination depth d_N + dd; around the object centre at depth z_c the samples span
[z_c - 1.0 R s, z_c + 0.8 R s] (the reference implementation's range; R = the prior's radius
bound, s = the object's scale). SDF values v_i give occupancies o_i = 1 / (1 + exp(v_i / sigma)),
termination weights alpha_i = o_i prod_{j<i} (1 - o_j), rendered mask M = sum_{i<=N} alpha_i and
depth D = sum alpha_i d_i (alpha_{N+1} = prod (1 - o_j) at the termination depth).

Derivatives without dividing by (1 - o_i), which vanishes inside the fruit: with the
transmittance T_k = prod_{j<k} (1 - o_j),
  dM/do_k = T_k U_k,  U_k = prod_{j>k} (1 - o_j)           (reverse cumulative product)
  dD/do_k = -dd T_k S_k, S_N = 1, S_k = 1 + (1 - o_{k+1}) S_{k+1}
(D = d_1 + dd sum_{i=2}^{N+1} T_i for uniform samples, and dT_i/do_k = -T_k prod_{k<j<i}(1 - o_j)).
The paper's Eq. for dD/do_i is the same quantity written with the division and without the sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.special import expit

from fruitmap.completer.decoding import SdfSamples
from fruitmap.completer.residual_block import (
    FitState,
    SdfRequests,
    TermRows,
    sdf_parameter_rows,
)
from fruitmap.completer.types import ViewObservation
from fruitmap.geometry import sim3
from fruitmap.geometry.camera import pixel_directions

# Sampling range around the object centre, in units of R s (reference implementation).
NEAR_RANGE = 1.0
FAR_RANGE = 0.8
# Sphere tracing along a ray: samples closer than SKIP_SAFETY x (v - FREE_MARGIN_SIGMAS sigma)
# ahead of a sample with SDF v are free space (o < e^-8 = 3e-4) and are not decoded.
FREE_MARGIN_SIGMAS = 8.0
SKIP_SAFETY = 0.9
# A ray stops once less than this fraction of it passes: the rest changes the rendered mask by
# less than 1e-4 and the depth by less than 1e-4 of the sampling range.
OPAQUE_TRANSMITTANCE = 1e-4
# A sample's SDF Jacobian is decoded only where its derivative coefficient is at least this
# share of the largest one of the evaluation (the default of RenderBlock's jacobian_tolerance):
# half the samples of 1e-4, 7-14 % less time at the same accuracy (decision 034).
JACOBIAN_TOLERANCE = 1e-2


@dataclass
class RaySet:
    """Sampled pixels of all views: one ray each, in its camera's frame."""

    view_index: np.ndarray  # (n,) int
    directions_camera: np.ndarray  # (n, 3), z = 1, so a point at z-depth d is d * direction
    measured_depth_m: np.ndarray  # (n,), 0 = no measurement
    foreground: np.ndarray  # (n,) bool
    T_world_camera: np.ndarray  # (K, 4, 4)

    def __len__(self) -> int:
        return len(self.view_index)


def sample_rays(
    views: list[ViewObservation],
    *,
    foreground_pixels: int,
    background_pixels: int,
    padding_px: int,
    rng: np.random.Generator,
) -> RaySet:
    """G_f pixels from each view's mask, G_b from the rest of its padded mask bounding box."""
    view_index, directions, depths, foreground, poses = [], [], [], [], []
    for _k, view in enumerate(views):
        mask = np.asarray(view.mask, dtype=bool)
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            continue
        h, w = mask.shape
        r0, r1 = max(rows.min() - padding_px, 0), min(rows.max() + padding_px + 1, h)
        c0, c1 = max(cols.min() - padding_px, 0), min(cols.max() + padding_px + 1, w)
        box = np.zeros_like(mask)
        box[r0:r1, c0:c1] = True
        bg_rows, bg_cols = np.nonzero(box & ~mask)
        fg = rng.choice(len(rows), size=min(foreground_pixels, len(rows)), replace=False)
        bg = rng.choice(len(bg_rows), size=min(background_pixels, len(bg_rows)), replace=False)
        v = np.concatenate([rows[fg], bg_rows[bg]]).astype(np.float64)
        u = np.concatenate([cols[fg], bg_cols[bg]]).astype(np.float64)
        # The project's one pixel convention (integer pixel = centre), as the renderer and
        # every back-projection use it.
        directions.append(pixel_directions(np.asarray(view.K, dtype=np.float64), u, v))
        # Index first, then widen: a float64 copy of a whole 4096 x 4096 crop is 128 MB.
        depths.append(np.asarray(view.depth_m)[v.astype(int), u.astype(int)].astype(np.float64))
        foreground.append(np.arange(len(u)) < len(fg))
        view_index.append(np.full(len(u), len(poses)))
        poses.append(np.asarray(view.T_world_camera, dtype=np.float64))
    if not poses:
        return RaySet(
            np.zeros(0, int), np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool), np.zeros((0, 4, 4))
        )
    return RaySet(
        np.concatenate(view_index),
        np.concatenate(directions),
        np.concatenate(depths),
        np.concatenate(foreground),
        np.stack(poses),
    )


@dataclass
class RenderedRays:
    """Rendered depth (n,) and mask (n,), and their derivatives w.r.t. each occupancy (n, N)."""

    depth: np.ndarray
    mask: np.ndarray
    d_depth_d_occupancy: np.ndarray
    d_mask_d_occupancy: np.ndarray


def render(occupancy: np.ndarray, first_depth: np.ndarray, step: np.ndarray) -> RenderedRays:
    """Render rays with occupancies (n, N) at depths first_depth + i * step, i = 0..N."""
    n, N = occupancy.shape
    free = 1.0 - occupancy
    transmittance = np.ones((n, N + 1))
    np.cumprod(free, axis=1, out=transmittance[:, 1:])
    before = transmittance[:, :N]  # T_k
    after = np.ones((n, N))  # U_k = prod_{j>k} (1 - o_j)
    after[:, :-1] = np.cumprod(free[:, :0:-1], axis=1)[:, ::-1]
    tail = np.ones((n, N))  # S_k
    for k in range(N - 2, -1, -1):
        tail[:, k] = 1.0 + free[:, k + 1] * tail[:, k + 1]
    depth = first_depth + step * transmittance[:, 1:].sum(axis=1)
    return RenderedRays(
        depth=depth,
        mask=1.0 - transmittance[:, N],
        d_depth_d_occupancy=-(step[:, None] * before * tail),
        d_mask_d_occupancy=before * after,
    )


class RenderBlock:
    """Depth and mask rows, one per ray (paper Eqs. 7-8), occluded background rays dropped.

    Cost control (none of it changes the model beyond ~1e-5 in any occupancy):
    - only samples inside a sphere of `decode_radius_m` (object frame; default the prior's
      radius bound) are decoded, the rest are free space (SDF = clamp distance);
    - with `trace`, each ray is decoded front to back like sphere tracing: an SDF value v lets
      the samples closer than 0.9 (v - 8 sigma) ahead be skipped (the SDF changes at most by the
      distance, and o < e^-8 there), and a ray stops once its transmittance is < 1e-4;
    - Jacobians are decoded only at samples whose derivative coefficient is at least
      `jacobian_tolerance` x the largest one (the others change a Jacobian row by less).
    """

    def __init__(
        self,
        rays: RaySet,
        *,
        samples_per_ray: int,
        radius_bound_m: float,
        clamp_distance_m: float,
        surface_noise_m: float,
        occlusion_threshold_m: float,
        depth_weight: float,
        mask_weight: float,
        depth_huber_m: float,
        use_depth: bool = True,
        use_mask: bool = True,
        decode_radius_m: float | None = None,
        trace: bool = True,
        jacobian_tolerance: float | None = None,
    ):
        self.rays = rays
        self.samples_per_ray = int(samples_per_ray)
        self.radius_bound_m = float(radius_bound_m)
        self.decode_radius_m = float(decode_radius_m or radius_bound_m)
        self.clamp_distance_m = float(clamp_distance_m)
        self.sigma = float(surface_noise_m)
        self.occlusion_threshold_m = float(occlusion_threshold_m)
        self.depth_weight = float(depth_weight)
        self.mask_weight = float(mask_weight)
        self.depth_huber_m = float(depth_huber_m)
        self.use_depth = use_depth
        self.use_mask = use_mask
        self.trace = trace
        self.jacobian_tolerance = float(
            JACOBIAN_TOLERANCE if jacobian_tolerance is None else jacobian_tolerance
        )
        self.sampling_centre_depth_m = np.zeros(len(rays.T_world_camera))
        self.sample_points_world = np.zeros((len(rays), self.samples_per_ray, 3))
        self.first_depth = np.zeros(len(rays))
        self.step = np.ones(len(rays))
        self.decoded_samples = 0
        self._need = np.zeros((len(rays), self.samples_per_ray), dtype=bool)
        self._points_need = np.zeros((0, 3))
        self._coefficients: list[np.ndarray] = []

    def centre_depths(self, state: FitState) -> tuple[np.ndarray, float]:
        """z-depth of the object centre in each camera, and the object's scale s (world/object)."""
        T_world_object = state.T_world_object
        scale = float(np.linalg.det(T_world_object[:3, :3]) ** (1.0 / 3.0))
        centre_world = T_world_object[:3, 3]
        R_wc, t_wc = self.rays.T_world_camera[:, :3, :3], self.rays.T_world_camera[:, :3, 3]
        centre_camera = np.einsum("kji,kj->ki", R_wc, centre_world[None] - t_wc)
        return centre_camera[:, 2], scale

    def set_sampling(self, state: FitState) -> None:
        """Place each view's ray samples around the current object centre (kept until reset)."""
        centre_depth, scale = self.centre_depths(state)
        extent = self.radius_bound_m * scale
        near = centre_depth - NEAR_RANGE * extent
        far = centre_depth + FAR_RANGE * extent
        N = self.samples_per_ray
        step_per_view = (far - near) / (N - 1)
        self.sampling_centre_depth_m = centre_depth
        k = self.rays.view_index
        self.first_depth = near[k]
        self.step = step_per_view[k]
        depths = self.first_depth[:, None] + self.step[:, None] * np.arange(N)
        points_camera = self.rays.directions_camera[:, None, :] * depths[:, :, None]
        R_wc, t_wc = self.rays.T_world_camera[k, :3, :3], self.rays.T_world_camera[k, :3, 3]
        self.sample_points_world = np.einsum("nij,nsj->nsi", R_wc, points_camera) + t_wc[:, None]

    def sampling_is_stale(self, state: FitState, tolerance: float = 0.1) -> bool:
        """True when the centre moved in depth by more than `tolerance` R s since set_sampling."""
        centre_depth, scale = self.centre_depths(state)
        moved = np.abs(centre_depth - self.sampling_centre_depth_m)
        return bool(np.any(moved > tolerance * self.radius_bound_m * scale))

    def _decode_steps(self, points: np.ndarray, inside: np.ndarray) -> SdfRequests:
        """SDF (n, N) at the samples: decoded inside the sphere, the clamp distance elsewhere;
        the bool array of decoded samples is kept in self._decoded. Yields the points to
        decode, front to back, and receives their SDF values (residual_block.SdfRequests)."""
        n, N = inside.shape
        sdf = np.full((n, N), self.clamp_distance_m)
        if not self.trace:
            sdf[inside] = yield points[inside]
            self._decoded = inside
            self.decoded_samples = int(inside.sum())
            return sdf
        decoded = np.zeros((n, N), dtype=bool)
        spacing = np.linalg.norm(points[:, 1] - points[:, 0], axis=1)  # object frame
        transmittance = np.ones(n)
        pointer = np.argmax(inside, axis=1)
        active = inside.any(axis=1)
        margin = FREE_MARGIN_SIGMAS * self.sigma
        rows_all = np.arange(n)
        while active.any():
            rays = rows_all[active]
            k = pointer[rays]
            v = yield points[rays, k]
            sdf[rays, k] = v
            decoded[rays, k] = True
            transmittance[rays] *= expit(v / self.sigma)  # 1 - o
            skip = np.floor(SKIP_SAFETY * np.maximum(v - margin, 0.0) / spacing[rays]).astype(
                np.int64
            )
            following = k + 1 + skip
            opaque = transmittance[rays] < OPAQUE_TRANSMITTANCE
            done = opaque | (following >= N)
            done |= ~inside[rays, np.minimum(following, N - 1)]
            # Behind an opaque point nothing is seen: treat the rest of the ray as inside.
            if opaque.any():
                opaque_rays = rays[opaque]
                rest = np.arange(N)[None, :] > k[opaque][:, None]
                block = sdf[opaque_rays]
                block[rest] = -self.clamp_distance_m
                sdf[opaque_rays] = block
            pointer[rays] = following
            active[rays[done]] = False
        self._decoded = decoded
        self.decoded_samples = int(decoded.sum())
        return sdf

    def evaluate_steps(self, state: FitState) -> SdfRequests:
        n, N = self.sample_points_world.shape[:2]
        points = sim3.act(state.T_object_world, self.sample_points_world.reshape(-1, 3))
        points = points.reshape(n, N, 3)
        inside = np.einsum("nsi,nsi->ns", points, points) < self.decode_radius_m**2
        sdf = yield from self._decode_steps(points, inside)
        occupancy = expit(-sdf / self.sigma)
        rendered = render(occupancy, self.first_depth, self.step)
        d_occupancy_d_sdf = -occupancy * (1.0 - occupancy) / self.sigma
        coefficients = []
        if self.use_depth:
            coefficients.append(rendered.d_depth_d_occupancy * d_occupancy_d_sdf)
        if self.use_mask:
            coefficients.append(rendered.d_mask_d_occupancy * d_occupancy_d_sdf)
        need = np.zeros((n, N), dtype=bool)
        for c in coefficients:
            magnitude = np.abs(c)
            need |= magnitude > self.jacobian_tolerance * magnitude.max(initial=0.0)
        need &= self._decoded
        self._need = need
        self._points_need = points[need]
        self._coefficients = [c[need] for c in coefficients]

        termination_depth = self.first_depth + N * self.step
        measured = self.rays.measured_depth_m
        background = ~self.rays.foreground
        occluded = (
            background & (measured > 0.0) & (measured < rendered.depth - self.occlusion_threshold_m)
        )
        weight = 1.0 / max(n, 1)
        terms = []
        if self.use_depth:
            target = np.where(background, termination_depth, measured)
            terms.append(
                TermRows(
                    name="depth",
                    residuals=rendered.depth - target,
                    jacobian=None,
                    weights=np.full(n, self.depth_weight * weight),
                    huber=self.depth_huber_m,
                    valid=(self.rays.foreground & (measured > 0.0)) | (background & ~occluded),
                )
            )
        if self.use_mask:
            terms.append(
                TermRows(
                    name="mask",
                    residuals=rendered.mask - self.rays.foreground.astype(np.float64),
                    jacobian=None,
                    weights=np.full(n, self.mask_weight * weight),
                    huber=np.inf,
                    valid=self.rays.foreground | ~occluded,
                )
            )
        return terms

    def jacobian_points(self) -> np.ndarray:
        return self._points_need

    def jacobian(self, samples: SdfSamples) -> list[np.ndarray]:
        n = len(self.rays)
        rows = sdf_parameter_rows(self._points_need, samples)
        ray_of_sample, _ = np.nonzero(self._need)
        columns = np.arange(len(ray_of_sample))
        # Sum the per-sample rows into one row per ray with a sparse (rays x samples) matrix.
        return [
            np.asarray(
                scipy.sparse.csr_matrix((c, (ray_of_sample, columns)), shape=(n, len(columns)))
                @ rows
            )
            for c in self._coefficients
        ]
