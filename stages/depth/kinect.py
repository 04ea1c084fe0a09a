"""Kinect v1 (structured-light) sensor model as pure array functions.

:func:`simulate_kinect` turns an ideal depth image (metres, camera frame of
:mod:`stages.depth.camera`, NaN where no surface) into what a Kinect v1 would report.
Masks (shadow, windows, range, grazing) are computed from the jittered *ideal* depth,
the values from the noisy, quantised disparity; in order:

1. lateral jitter: every pixel reads a neighbour's ideal depth through a smooth random
   displacement field (nearest-neighbour lookup, so no value between two surfaces);
2. projector shadow: the IR projector sits ``baseline_m`` along +x of the camera;
   pixels it cannot see get no depth (z-buffer along rows in projector coordinates);
3. range limits and grazing incidence -> no depth;
4. window dropout at disparity discontinuities and on parts thinner than a window;
5. disparity ``d = f_d b / z`` plus a smooth regional field plus white Gaussian noise,
   rounded to ``subpixel_step_px`` and converted back to depth.

Sources of the constants (see :class:`KinectParams`): Khoshelham & Elberink 2012,
"Accuracy and resolution of Kinect depth data for indoor mapping applications"
(triangulation geometry, z^2 error growth, f ~ 580 px, b ~ 7.5 cm); Konolige & Mihelich,
"Technical description of Kinect calibration" (ROS wiki; 1/8-pixel disparity steps);
Nguyen, Izadi & Lovell 2012, "Modeling Kinect sensor noise for improved 3D
reconstruction and tracking" (axial sigma_z(z) and lateral noise); Handa et al. 2014
(ICL-NUIM), after Barron & Malik's Kinect noise simulation (random pixel shift plus
disparity noise plus 1/8-px rounding); Gschwandtner et al. 2011, BlenSor (window-based
invalidation). Quantities are in metres (depth) and pixels (disparity, image).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from pydantic import Field, model_validator
from scipy.special import ndtri

from pipeline.errors import InputError
from stages.depth.camera import Intrinsics, ParamsModel, check_depth_image


class KinectParams(ParamsModel):
    """Switches and constants of the Kinect v1 model (defaults: every effect on).

    Geometry and quantisation: ``baseline_m`` = 0.075 m and ``disparity_focal_px`` =
    580 px (Khoshelham & Elberink 2012); ``subpixel_step_px`` = 1/8 px (Konolige &
    Mihelich). The depth step is ``z^2 step / (f_d b)`` = 2.87e-3 z^2 m, as measured on
    real frames (shared/real-depth: about 2.7-2.85e-3 z^2). ``f_d`` is the IR camera's
    focal length, kept apart from the output intrinsics because registering depth to
    another camera does not change its values.

    Axial noise: Nguyen et al. 2012 fit sigma_z(z) = 0.0012 + 0.0019 (z - 0.4)^2 m for
    surfaces facing the camera. The model treats it as the total per-pixel standard
    deviation and splits it, in disparity, into the regional field
    (``regional_sigma_px``), quantisation (step^2 / 12) and white Gaussian noise (the
    remainder, at least ``min_white_fraction`` of the total). Patch fits remove the
    smooth regional part, as they do on real frames.

    Lateral: Nguyen et al. measure ~0.8 px lateral noise at edges; a displacement of
    ``lateral_sigma_px`` = 0.75 px per axis, rounded to the nearest pixel, gives an edge
    position error of sqrt(0.75^2 + 1/12) ~ 0.8 px (after Handa et al. / Barron & Malik,
    who shift the pixel lookup randomly but interpolate, which makes flying pixels).

    Dropout, range and grazing thresholds are project choices in the spirit of
    BlenSor's window-based invalidation: the sensor's block matching fails where its
    window straddles a disparity jump or sees a structure thinner than the window.
    The 0.5-6 m range and the 75 degree incidence cut are project choices (Khoshelham &
    Elberink quote 0.5-5 m; Nguyen's angular term grows without bound towards 90 deg).
    """

    projector_shadow: bool = True
    disparity_noise: bool = True
    quantise_disparity: bool = True
    regional_field: bool = True
    lateral_jitter: bool = True
    edge_dropout: bool = True
    thin_dropout: bool = True
    range_limits: bool = True
    grazing_limit: bool = True

    baseline_m: float = Field(0.075, gt=0.0, le=1.0)
    disparity_focal_px: float = Field(580.0, gt=0.0)
    subpixel_step_px: float = Field(0.125, gt=0.0, le=1.0)
    sigma_z0_m: float = Field(0.0012, ge=0.0)  # Nguyen 2012, constant term
    sigma_z_quad_m: float = Field(0.0019, ge=0.0)  # Nguyen 2012, per (m - 0.4 m)^2
    sigma_z_ref_m: float = Field(0.4, ge=0.0)  # Nguyen 2012, z offset of the quadratic
    min_white_fraction: float = Field(0.25, ge=0.0, le=1.0)
    regional_sigma_px: float = Field(0.04, ge=0.0)  # disparity px: 0.9 mm at 1 m, 3.7 mm at 2 m (1 sigma)
    regional_cell_px: int = Field(32, ge=4, le=512)  # correlation scale of the field, px
    lateral_sigma_px: float = Field(0.75, ge=0.0, le=5.0)
    edge_window_px: int = Field(5, ge=3, le=31)
    edge_threshold_px: float = Field(1.0, gt=0.0)  # disparity range within the window
    edge_dropout_prob: float = Field(0.5, ge=0.0, le=1.0)
    thin_window_px: int = Field(5, ge=3, le=31)
    thin_threshold_px: float = Field(1.0, gt=0.0)  # disparity above the window's opening
    thin_dropout_prob: float = Field(0.8, ge=0.0, le=1.0)
    min_range_m: float = Field(0.5, ge=0.0)
    max_range_m: float = Field(6.0, gt=0.0)
    max_incidence_deg: float = Field(75.0, gt=0.0, lt=90.0)

    @model_validator(mode="after")
    def _check_consistent(self) -> "KinectParams":
        if self.min_range_m >= self.max_range_m:
            raise ValueError(
                f"min_range_m, max_range_m: expected min_range_m < max_range_m, "
                f"got {self.min_range_m!r} >= {self.max_range_m!r}"
            )
        for key in ("edge_window_px", "thin_window_px"):
            if getattr(self, key) % 2 == 0:
                raise ValueError(f"{key}: expected an odd window size in pixels, got {getattr(self, key)!r}")
        return self

    @property
    def fb_px_m(self) -> float:
        """Disparity-depth constant f_d * b (pixel metres): d = fb / z."""
        return self.disparity_focal_px * self.baseline_m


def nguyen_sigma_z(z_m: np.ndarray | float, params: KinectParams | None = None) -> np.ndarray:
    """Nguyen et al. 2012 axial noise sigma_z(z) = s0 + s2 (z - z0)^2, metres."""
    p = params or KinectParams()
    z = np.asarray(z_m)
    return p.sigma_z0_m + p.sigma_z_quad_m * (z - p.sigma_z_ref_m) ** 2


def depth_step_m(z_m: np.ndarray | float, params: KinectParams | None = None) -> np.ndarray:
    """Spacing of the depth values the model can output near z: z^2 step / (f_d b), metres."""
    p = params or KinectParams()
    return np.asarray(z_m) ** 2 * p.subpixel_step_px / p.fb_px_m


@lru_cache(maxsize=8)
def _pixel_grid(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Read-only float32 column (u) and row (v) index images."""
    u = np.ascontiguousarray(np.broadcast_to(np.arange(width, dtype=np.float32), (height, width)))
    v = np.ascontiguousarray(np.broadcast_to(np.arange(height, dtype=np.float32)[:, None], (height, width)))
    u.setflags(write=False)
    v.setflags(write=False)
    return u, v


@lru_cache(maxsize=1)
def _normal_table() -> np.ndarray:
    """N(0, 1) quantiles at the midpoints of 2^16 equiprobable bins (read-only)."""
    table = ndtri((np.arange(65536, dtype=np.float64) + 0.5) / 65536.0).astype(np.float32)
    table.setflags(write=False)
    return table


def standard_normal(shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """float32 N(0, 1) samples drawn by inverse-CDF table lookup.

    Exact quantiles of the normal distribution, truncated at +-4.3 sigma; about three
    times faster than ``Generator.standard_normal`` for image-sized float32 draws,
    which dominated the frame time.
    """
    return _normal_table().take(rng.integers(0, 65536, size=shape, dtype=np.uint16))


def smooth_field(shape: tuple[int, int], cell_px: int, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean, about unit-variance random field, smooth over ``cell_px`` pixels.

    White noise on a grid of cells (with a margin) is Gaussian-blurred (sigma = one
    cell), scaled to unit variance by the blur kernel's norm, cropped and upsampled
    bicubically, which keeps the variance of a field this smooth within a few percent.
    """
    height, width = shape
    margin = 4
    gh, gw = -(-height // cell_px) + 1 + 2 * margin, -(-width // cell_px) + 1 + 2 * margin
    coarse = standard_normal((gh, gw), rng)
    kernel = cv2.getGaussianKernel(9, 1.0, cv2.CV_32F)
    coarse = cv2.sepFilter2D(coarse, -1, kernel, kernel) / np.float32(np.sum(kernel**2))
    core = coarse[margin:-margin, margin:-margin]
    # Each core sample becomes a cell_px x cell_px block of the image.
    up = cv2.resize(core, (core.shape[1] * cell_px, core.shape[0] * cell_px), interpolation=cv2.INTER_CUBIC)
    return np.ascontiguousarray(up[:height, :width])


def jitter_nearest(depth_m: np.ndarray, sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """Resample each pixel from a randomly displaced neighbour (nearest, no blending).

    The displacement field is drawn at half resolution and bilinearly upsampled (so
    neighbouring pixels shift together, giving Kinect-like ragged edges), with a 1.6x
    gain that restores per-pixel standard deviation ``sigma_px`` on both axes.
    """
    height, width = depth_m.shape
    half = ((height + 1) // 2, (width + 1) // 2)
    # Bilinear 2x upsampling averages with weights (0.75, 0.25) per axis: variance
    # factor 0.625^2, hence the gain 1 / 0.625.
    gain = np.float32(sigma_px / 0.625)
    u, v = _pixel_grid(height, width)
    dx = cv2.resize(standard_normal(half, rng), (width, height), interpolation=cv2.INTER_LINEAR)
    dy = cv2.resize(standard_normal(half, rng), (width, height), interpolation=cv2.INTER_LINEAR)
    map_x = cv2.scaleAdd(dx, gain, u)
    map_y = cv2.scaleAdd(dy, gain, v)
    return cv2.remap(depth_m, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)


def projector_shadow_mask(depth_m: np.ndarray, fx_px: float, baseline_m: float) -> np.ndarray:
    """Pixels the projector (at +x of the camera by ``baseline_m``) cannot illuminate.

    A camera pixel (u, z) lands at projector column u_p = u - f b / z on the same row.
    Walking a row from the projector's side, a pixel is hidden when some pixel to its
    right (nearer the projector) maps to a smaller u_p: a running minimum from the
    right is the projector's z-buffer. A step from z_f (right) to z_b leaves a shadow
    f b (1/z_f - 1/z_b) px wide left of the step. NaN pixels occlude nothing.
    """
    u, _ = _pixel_grid(*depth_m.shape)
    with np.errstate(invalid="ignore"):
        u_proj = u - np.float32(fx_px * baseline_m) / depth_m
    np.nan_to_num(u_proj, copy=False, nan=np.inf)
    seen_min = np.minimum.accumulate(u_proj[:, ::-1], axis=1)[:, ::-1]
    hidden = np.zeros(depth_m.shape, dtype=bool)
    np.greater(u_proj[:, :-1], seen_min[:, 1:], out=hidden[:, :-1])
    return hidden


def _small_gradient(w: np.ndarray, axis: int) -> np.ndarray:
    """Of the forward and backward differences, the one smaller in magnitude.

    The one-sided choice keeps a depth step from looking like a steep surface on both
    of its sides (the edge windows deal with discontinuities).
    """
    def cut(start, stop):  # slice along ``axis`` only, no transposed (slow) views
        return (slice(None), slice(start, stop)) if axis == 1 else (slice(start, stop), slice(None))

    d = w[cut(1, None)] - w[cut(None, -1)]
    mag = np.abs(d)
    grad = np.empty_like(w)
    grad[cut(0, 1)] = d[cut(0, 1)]
    grad[cut(-1, None)] = d[cut(-1, None)]
    inner = grad[cut(1, -1)]
    np.copyto(inner, d[cut(1, None)])
    np.copyto(inner, d[cut(None, -1)], where=mag[cut(None, -1)] <= mag[cut(1, None)])
    return grad


@lru_cache(maxsize=8)
def _incidence_geometry(intrinsics: Intrinsics, max_incidence_deg: float) -> tuple[np.ndarray, ...]:
    """On the half-resolution grid of :func:`grazing_mask`: u - cx, v - cy (pixels)
    and cos^2(max) * |ray|^2, read-only."""
    u, v = _pixel_grid(*intrinsics.shape)
    du = u[::2, ::2] - np.float32(intrinsics.cx)
    dv = v[::2, ::2] - np.float32(intrinsics.cy)
    ray2 = (du / np.float32(intrinsics.fx)) ** 2 + (dv / np.float32(intrinsics.fy)) ** 2 + np.float32(1.0)
    limit = np.float32(np.cos(np.radians(max_incidence_deg)) ** 2) * ray2
    for arr in (du, dv, limit):
        arr.setflags(write=False)
    return du, dv, limit


def grazing_mask(depth_m: np.ndarray, intrinsics: Intrinsics, max_incidence_deg: float) -> np.ndarray:
    """Pixels whose surface is seen at more than ``max_incidence_deg`` from its normal.

    With w = 1/z locally linear, w = a (u - cx) + b (v - cy) + c, the plane normal is
    (a fx, b fy, c) and its dot product with the pixel ray (x, y, 1) is w, so
    cos(theta) = w / (|n| |ray|), with a, b from one-sided differences. Evaluated on
    every second pixel and row (orientation is smooth; a quarter of the cost) and
    upsampled by pixel replication. No-return pixels count as w = 0 (infinitely far)
    and are themselves flagged.
    """
    w = np.float32(1.0) / depth_m[::2, ::2]
    np.nan_to_num(w, copy=False, nan=0.0)
    a = _small_gradient(w, axis=1)
    b = _small_gradient(w, axis=0)
    du, dv, limit = _incidence_geometry(intrinsics, float(max_incidence_deg))
    a *= np.float32(0.5)  # differences span 2 px
    b *= np.float32(0.5)
    c = w - a * du
    c -= b * dv
    n2 = c * c
    a *= np.float32(intrinsics.fx)
    b *= np.float32(intrinsics.fy)
    n2 += a * a
    n2 += b * b
    n2 *= limit
    half = (w * w < n2).view(np.uint8)
    height, width = depth_m.shape
    full = cv2.resize(half, (2 * half.shape[1], 2 * half.shape[0]), interpolation=cv2.INTER_NEAREST)
    return full[:height, :width].view(bool)


def window_dropout_mask(disparity_px: np.ndarray, params: KinectParams, rng: np.random.Generator) -> np.ndarray:
    """Random dropout where the matching window sees a disparity jump or a thin part.

    Edge: pixels whose ``edge_window_px`` window (valid pixels only) spans more than
    ``edge_threshold_px`` of disparity drop with ``edge_dropout_prob``. Thin: pixels
    nearer than the morphological opening of the disparity (structures narrower than
    ``thin_window_px``, no-return counted as far) by ``thin_threshold_px`` drop with
    ``thin_dropout_prob``.
    """
    valid = np.isfinite(disparity_px)
    d_far = np.where(valid, disparity_px, np.float32(0.0))  # no return = infinitely far
    drop = np.zeros(disparity_px.shape, dtype=bool)
    candidates = []
    if params.edge_dropout:
        k = np.ones((params.edge_window_px,) * 2, np.uint8)
        d_high = np.where(valid, disparity_px, np.float32(np.inf))
        span = cv2.dilate(d_far, k) - cv2.erode(d_high, k)
        candidates.append((span > params.edge_threshold_px, params.edge_dropout_prob))
    if params.thin_dropout:
        k = np.ones((params.thin_window_px,) * 2, np.uint8)
        opened = cv2.morphologyEx(d_far, cv2.MORPH_OPEN, k)
        candidates.append((d_far - opened > params.thin_threshold_px, params.thin_dropout_prob))
    for cand, prob in candidates:
        idx = np.flatnonzero(cand & valid)
        drop.flat[idx[rng.random(idx.size) < prob]] = True
    return drop


def _white_sigma_px(z: np.ndarray, params: KinectParams) -> np.ndarray:
    """Per-pixel white disparity noise: Nguyen's total minus regional and quantisation."""
    total = nguyen_sigma_z(z, params).astype(np.float32) * np.float32(params.fb_px_m) / (z * z)
    other = 0.0
    if params.quantise_disparity:
        other += params.subpixel_step_px**2 / 12.0
    if params.regional_field:
        other += params.regional_sigma_px**2
    var = total * total - np.float32(other)
    floor = (np.float32(params.min_white_fraction) * total) ** 2
    return np.sqrt(np.maximum(var, floor))


def simulate_kinect(
    depth_m: np.ndarray,
    intrinsics: Intrinsics,
    params: KinectParams,
    rng: np.random.Generator,
) -> np.ndarray:
    """Kinect v1 measurement of an ideal depth image.

    Args:
        depth_m: (height, width) ideal depth (z, camera frame) in metres, NaN or +inf
            where the ray hits nothing.
        intrinsics: Output camera intrinsics (pixels); ``fx`` sets the shadow width.
        params: Sensor model switches and constants.
        rng: Explicitly seeded generator; the only source of randomness.

    Returns:
        float32 (height, width) measured depth in metres, NaN where there is no return.

    Raises:
        InputError: ``rng`` is not a numpy Generator, or the image is unusable.
    """
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng: expected a seeded numpy.random.Generator, got {type(rng).__name__}")
    if not isinstance(params, KinectParams):
        raise InputError(f"params: expected KinectParams, got {type(params).__name__}")
    z = check_depth_image(depth_m, intrinsics)
    if not np.isfinite(z).any():
        return np.full(z.shape, np.nan, dtype=np.float32)

    if params.lateral_jitter and params.lateral_sigma_px > 0:
        z = jitter_nearest(z, params.lateral_sigma_px, rng)
    drop = ~np.isfinite(z)
    if params.range_limits:
        with np.errstate(invalid="ignore"):
            drop |= (z < params.min_range_m) | (z > params.max_range_m)
    if params.projector_shadow:
        drop |= projector_shadow_mask(z, intrinsics.fx, params.baseline_m)
    if params.grazing_limit:
        drop |= grazing_mask(z, intrinsics, params.max_incidence_deg)
    fb = np.float32(params.fb_px_m)
    disparity = fb / z
    if params.edge_dropout or params.thin_dropout:
        drop |= window_dropout_mask(disparity, params, rng)

    if params.regional_field and params.regional_sigma_px > 0:
        field = smooth_field(z.shape, params.regional_cell_px, rng)
        disparity += np.float32(params.regional_sigma_px) * field
    if params.disparity_noise:
        disparity += _white_sigma_px(z, params) * standard_normal(z.shape, rng)
    if params.quantise_disparity:
        step = np.float32(params.subpixel_step_px)
        disparity = np.rint(disparity / step) * step
    out = fb / disparity
    out[drop] = np.nan
    return out


def to_millimetres_u16(depth_m: np.ndarray) -> np.ndarray:
    """Depth in metres (NaN invalid) to uint16 millimetres (0 invalid), rounded.

    Raises:
        InputError: A depth outside (0, 65.535] m, which uint16 mm cannot hold.
    """
    z = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(z)
    mm = np.rint(np.where(valid, z, 0.0) * 1000.0)
    if np.any(valid & ((mm < 1) | (mm > 65535))):
        raise InputError("depth_m: expected depths in [0.0005, 65.535] m (or NaN) to store as uint16 mm")
    return mm.astype(np.uint16)


def from_millimetres_u16(depth_mm: np.ndarray) -> np.ndarray:
    """uint16 millimetres (0 invalid) to float32 metres (NaN invalid)."""
    mm = np.asarray(depth_mm)
    if mm.dtype != np.uint16:
        raise InputError(f"depth_mm: expected a uint16 millimetre image, got dtype {mm.dtype}")
    out = mm.astype(np.float32) / np.float32(1000.0)
    out[mm == 0] = np.nan
    return out
