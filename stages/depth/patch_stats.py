"""Depth-noise statistics that can be measured alike on real and synthetic frames.

Implements the patch-fit protocol of ``shared/real-depth/README.md``:

1. tile the image into non-overlapping 11x11-pixel patches (from the top-left corner)
   and keep those whose 121 pixels are all valid;
2. fit inverse depth by least squares, ``1/z = a (u - cx) + b (v - cy) + c`` (exact for
   a plane seen by a pinhole camera);
3. convert the residuals to depth by multiplying them by z^2 (first-order
   ``dz = -z^2 d(1/z)``) and take ``sigma = sqrt(SSR / (121 - 3))``;
4. drop patches whose fitted plane is inclined more than 60 degrees to the viewing ray
   through the patch centre;
5. report the median sigma per bin of mean patch depth.

Patch fits absorb noise that is correlated over more than a few pixels, so they are a
lower bound on the per-pixel noise. :func:`quantisation_step` measures the spacing of
the distinct depth values a disparity sensor can output.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from pipeline.errors import InputError
from stages.depth.camera import Intrinsics, check_depth_image

PATCH_PX = 11
MAX_INCLINATION_DEG = 60.0
# Depth bins (metres) of the README's measured figures.
README_BINS_M: tuple[tuple[float, float], ...] = ((1.0, 1.25), (1.25, 1.5), (1.5, 2.0), (2.0, 2.5))


class PatchFits(NamedTuple):
    """Per-patch results of :func:`fit_patches` (one entry per kept patch).

    Attributes:
        mean_depth_m: Mean measured depth of the patch, metres.
        sigma_m: Residual standard deviation converted to depth, metres.
        inclination_deg: Angle between the fitted plane's normal and the viewing ray
            through the patch centre, degrees (0 = facing the camera).
        centre_uv_px: (n, 2) patch centre (u, v), pixels.
    """

    mean_depth_m: np.ndarray
    sigma_m: np.ndarray
    inclination_deg: np.ndarray
    centre_uv_px: np.ndarray


def fit_patches(
    depth_m: np.ndarray,
    intrinsics: Intrinsics,
    patch_px: int = PATCH_PX,
    max_inclination_deg: float = MAX_INCLINATION_DEG,
) -> PatchFits:
    """Fit inverse-depth planes to all-valid non-overlapping patches.

    Args:
        depth_m: (height, width) depth in metres, NaN for invalid pixels.
        intrinsics: Camera intrinsics of the image (pixels).
        patch_px: Patch side in pixels (the protocol uses 11).
        max_inclination_deg: Patches whose fitted plane is more inclined than this to
            the viewing ray are dropped.

    Returns:
        The kept patches' statistics, float64.
    """
    if patch_px < 3:
        raise InputError(f"patch_px: expected an integer >= 3, got {patch_px!r}")
    depth = check_depth_image(depth_m, intrinsics).astype(np.float64)
    rows, cols = depth.shape[0] // patch_px, depth.shape[1] // patch_px
    n = patch_px * patch_px
    # (rows, cols, p, p) -> (patches, p*p), patch-major.
    tiles = depth[: rows * patch_px, : cols * patch_px].reshape(rows, patch_px, cols, patch_px)
    tiles = tiles.transpose(0, 2, 1, 3).reshape(rows * cols, n)
    keep = np.isfinite(tiles).all(axis=1)
    z = tiles[keep]
    idx = np.flatnonzero(keep)
    centre_u = (idx % cols) * patch_px + (patch_px - 1) / 2.0
    centre_v = (idx // cols) * patch_px + (patch_px - 1) / 2.0

    # The design matrix in patch-local coordinates spans the same model as
    # a (u - cx) + b (v - cy) + c, so one pseudo-inverse serves every patch.
    local = np.arange(patch_px, dtype=np.float64) - (patch_px - 1) / 2.0
    du, dv = np.meshgrid(local, local)  # du varies along columns, as u does
    design = np.column_stack([du.ravel(), dv.ravel(), np.ones(n)])
    inv_z = 1.0 / z
    coef = inv_z @ np.linalg.pinv(design).T  # (patches, 3): a, b, w at the centre
    residual_m = (inv_z - coef @ design.T) * z * z
    sigma = np.sqrt(np.einsum("ij,ij->i", residual_m, residual_m) / (n - 3))

    # Plane normal from the inverse-depth fit: 1/z = n . ray with ray = ((u-cx)/fx,
    # (v-cy)/fy, 1) gives n = (a fx, b fy, c) with c the intercept at the principal
    # point; n . ray_centre equals the fitted inverse depth at the centre.
    a, b, w_centre = coef[:, 0], coef[:, 1], coef[:, 2]
    x = (centre_u - intrinsics.cx) / intrinsics.fx
    y = (centre_v - intrinsics.cy) / intrinsics.fy
    c = w_centre - a * (centre_u - intrinsics.cx) - b * (centre_v - intrinsics.cy)
    normal_norm = np.sqrt((a * intrinsics.fx) ** 2 + (b * intrinsics.fy) ** 2 + c**2)
    ray_norm = np.sqrt(x * x + y * y + 1.0)
    cos_incl = np.clip(np.abs(w_centre) / (normal_norm * ray_norm), 0.0, 1.0)
    inclination = np.degrees(np.arccos(cos_incl))

    ok = inclination <= max_inclination_deg
    return PatchFits(
        mean_depth_m=z.mean(axis=1)[ok],
        sigma_m=sigma[ok],
        inclination_deg=inclination[ok],
        centre_uv_px=np.column_stack([centre_u, centre_v])[ok],
    )


def median_sigma_by_depth(
    fits: PatchFits | Sequence[PatchFits],
    bins_m: Sequence[tuple[float, float]] = README_BINS_M,
    min_patches: int = 5,
) -> list[dict[str, float]]:
    """Median patch sigma per bin of mean patch depth.

    Args:
        fits: One frame's fits, or several frames' fits pooled together.
        bins_m: ``(low, high)`` depth bins in metres, half-open ``[low, high)``.
        min_patches: Bins with fewer patches report NaN.

    Returns:
        One dict per bin: ``lo_m``, ``hi_m``, ``n_patches``, ``median_sigma_m``.
    """
    fit_list = [fits] if isinstance(fits, PatchFits) else list(fits)
    depth = np.concatenate([f.mean_depth_m for f in fit_list])
    sigma = np.concatenate([f.sigma_m for f in fit_list])
    out = []
    for lo, hi in bins_m:
        sel = sigma[(depth >= lo) & (depth < hi)]
        med = float(np.median(sel)) if sel.size >= min_patches else float("nan")
        out.append({"lo_m": float(lo), "hi_m": float(hi), "n_patches": int(sel.size), "median_sigma_m": med})
    return out


def quantisation_step(depth_values: np.ndarray, band_m: tuple[float, float] | None = None) -> float:
    """Spacing of the distinct depth values, metres.

    Pass values from a narrow depth band (or give ``band_m``), since the step of a
    disparity sensor grows with z^2. Sorted unique values are differenced; gaps of
    more than 1.6 median gaps (levels the band never hit) are left out and the rest
    averaged, because the stored values are rounded (real frames: to 0.2 mm) so single
    gaps alternate around the true step.

    Args:
        depth_values: Depths in metres, any shape; NaN and values <= 0 are ignored.
        band_m: Optional ``(low, high)`` band, metres, to restrict the values to.

    Returns:
        The mean spacing of adjacent levels, metres.

    Raises:
        InputError: Fewer than three distinct levels to measure.
    """
    z = np.asarray(depth_values, dtype=np.float64).ravel()
    z = z[np.isfinite(z) & (z > 0.0)]
    if band_m is not None:
        z = z[(z >= band_m[0]) & (z < band_m[1])]
    levels = np.unique(z)
    if levels.size < 3:
        raise InputError(
            f"depth_values: expected at least 3 distinct depth levels"
            f"{'' if band_m is None else f' in {band_m} m'}, got {levels.size}"
        )
    gaps = np.diff(levels)
    single = gaps[gaps < 1.6 * np.median(gaps)]
    return float(single.mean())
