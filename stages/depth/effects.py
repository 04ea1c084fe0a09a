"""The individual effects of the Kinect v1 model, as pure array functions.

:func:`stages.depth.kinect.simulate_kinect` composes them (its docstring gives the order
and the sources); each is usable, and tested, on its own. Depths are metres (float32,
NaN = no return) in the camera frame of :mod:`stages.depth.camera`; disparities and
displacements are pixels; every random draw comes from the generator passed in.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from scipy.special import ndtri

from stages.depth.camera import Intrinsics
from stages.depth.kinect_params import KinectParams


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

    Exact quantiles of the normal distribution, truncated at +-4.3 sigma; faster than
    ``Generator.standard_normal`` for image-sized float32 draws, which dominated the frame
    time (docs/performance.md, "Measured choices").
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
    np.copyto(u_proj, np.float32(np.inf), where=np.isnan(u_proj))  # np.nan_to_num takes 10x as long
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
    np.copyto(w, np.float32(0.0), where=np.isnan(w))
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


def window_dropout_mask(disparity_px: np.ndarray, params: "KinectParams", rng: np.random.Generator) -> np.ndarray:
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
