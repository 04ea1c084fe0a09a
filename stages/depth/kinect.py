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

The effects live in :mod:`stages.depth.effects`, the parameters in
:mod:`stages.depth.kinect_params`. Sources of the constants (see :class:`KinectParams`): Khoshelham & Elberink 2012,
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

import numpy as np

from pipeline.errors import InputError
from stages.depth.camera import Intrinsics, check_depth_image
from stages.depth.effects import (
    grazing_mask,
    jitter_nearest,
    projector_shadow_mask,
    smooth_field,
    standard_normal,
    window_dropout_mask,
)
from stages.depth.kinect_params import KinectParams


def nguyen_sigma_z(z_m: np.ndarray | float, params: KinectParams | None = None) -> np.ndarray:
    """Nguyen et al. 2012 axial noise sigma_z(z) = s0 + s2 (z - z0)^2, metres."""
    p = params or KinectParams()
    z = np.asarray(z_m)
    return p.sigma_z0_m + p.sigma_z_quad_m * (z - p.sigma_z_ref_m) ** 2


def depth_step_m(z_m: np.ndarray | float, params: KinectParams | None = None) -> np.ndarray:
    """Spacing of the depth values the model can output near z: z^2 step / (f_d b), metres."""
    p = params or KinectParams()
    return np.asarray(z_m) ** 2 * p.subpixel_step_px / p.fb_px_m


def _white_sigma_px(z: np.ndarray, params: KinectParams) -> np.ndarray:
    """Per-pixel white disparity noise: Nguyen's total minus regional and quantisation.

    In place on two float32 images, in the operation order of :func:`nguyen_sigma_z`
    (the same bits as fresh temporaries per step, in less time).
    """
    total = z - params.sigma_z_ref_m
    np.square(total, out=total)
    total *= params.sigma_z_quad_m
    total += params.sigma_z0_m  # sigma_z(z), metres
    total *= np.float32(params.fb_px_m)
    scratch = z * z
    total /= scratch  # sigma in disparity pixels
    other = 0.0
    if params.quantise_disparity:
        other += params.subpixel_step_px**2 / 12.0
    if params.regional_field:
        other += params.regional_sigma_px**2
    var = np.square(total, out=scratch)
    var -= np.float32(other)
    floor = total
    floor *= np.float32(params.min_white_fraction)
    np.square(floor, out=floor)
    np.maximum(var, floor, out=var)
    return np.sqrt(var, out=var)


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
