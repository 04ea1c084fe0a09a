"""Two published depth-sensor noise models, implemented apart from :mod:`stages.depth.kinect`.

The models are trained on frames from the project's Kinect v1 model; these recipes are the
sensors they were not trained on, for the robustness suite (:mod:`stages.depth.shifts`).
Each turns an ideal depth image (metres, camera frame of :mod:`stages.depth.camera`, NaN
where nothing is hit) into a measured one with its own noise, quantisation and dropout, and
shares no code with the Kinect model (only the camera geometry).

- :func:`khoshelham_elberink` (K. Khoshelham, S. O. Elberink, "Accuracy and resolution of
  Kinect depth data for indoor mapping applications", Sensors 12(2), 2012): a structured-
  light sensor described by its measured accuracy alone: a random depth error that grows
  quadratically, ``sigma_z = k z^2`` with ``k = 1.6e-3 /m`` (4 cm at 5 m, as measured
  there), applied in depth rather than in disparity; depth values on a resolution grid
  that grows as ``r z^2`` (``r = 2.8e-3 /m``: 7 cm at 5 m); the 0.5 to 5 m range of that
  study; no lateral error. Its dropout: depth discontinuities (a 3 x 3 window whose depths
  span more than a share of their depth) and isolated speckle.
- :func:`fankhauser_tof` (P. Fankhauser et al., "Kinect v2 for mobile robot navigation:
  evaluation and modeling", ICAR 2015): a time-of-flight sensor, so no projector shadow;
  its axial noise ``sigma_z(z, theta) = 1.5 - 0.5 z + 0.3 z^2 + 0.1 z^1.5 theta^2 /
  (pi/2 - theta)^2`` mm (z in m, theta the incidence angle), a lateral noise of 1.6 px
  (here a random displacement of each pixel's lookup, interpolated bilinearly, so pixels
  at an edge mix the two surfaces: ToF's flying pixels), no return beyond 80 degrees of
  incidence or outside 0.5 to 4.5 m, and isolated speckle.
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np
from pydantic import Field

from pipeline.errors import InputError
from stages.depth.camera import Intrinsics, ParamsModel, check_depth_image, pixel_rays

RECIPES = ("khoshelham_elberink", "fankhauser_tof")
Recipe = Literal["khoshelham_elberink", "fankhauser_tof"]


class KhoshelhamElberinkParams(ParamsModel):
    """Constants of :func:`khoshelham_elberink` (metres)."""

    sigma_k_per_m: float = Field(1.6e-3, ge=0.0, le=0.1, description="sigma_z = k z^2 (Khoshelham & Elberink)")
    resolution_k_per_m: float = Field(2.8e-3, ge=0.0, le=0.1, description="depth grid step r z^2")
    min_range_m: float = Field(0.5, ge=0.0)
    max_range_m: float = Field(5.0, gt=0.0)
    edge_share: float = Field(0.04, gt=0.0, le=1.0, description="3x3 depth span over depth above this: no return")
    speckle_prob: float = Field(0.02, ge=0.0, le=1.0, description="isolated no-return pixels")


class FankhauserToFParams(ParamsModel):
    """Constants of :func:`fankhauser_tof` (millimetres and metres as named)."""

    sigma_mm: tuple[float, float, float] = Field((1.5, -0.5, 0.3), description="a + b z + c z^2 (mm, z in m)")
    angle_mm: float = Field(0.1, ge=0.0, description="the angular term's factor (mm)")
    lateral_sigma_px: float = Field(1.6, ge=0.0, le=10.0)
    max_incidence_deg: float = Field(80.0, gt=0.0, lt=90.0)
    min_range_m: float = Field(0.5, ge=0.0)
    max_range_m: float = Field(4.5, gt=0.0)
    speckle_prob: float = Field(0.01, ge=0.0, le=1.0)


def _prepare(depth_m: np.ndarray, intrinsics: Intrinsics, rng: np.random.Generator) -> np.ndarray:
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng: expected a seeded numpy.random.Generator, got {type(rng).__name__}")
    z = check_depth_image(depth_m, intrinsics).astype(np.float32, copy=True)
    z[~np.isfinite(z)] = np.nan
    return z


def _speckle(shape: tuple[int, int], prob: float, rng: np.random.Generator) -> np.ndarray:
    return rng.random(shape, dtype=np.float32) < np.float32(prob)


def khoshelham_elberink(depth_m: np.ndarray, intrinsics: Intrinsics, params: KhoshelhamElberinkParams,
                        rng: np.random.Generator) -> np.ndarray:
    """Measured depth (float32 m, NaN = none) of an ideal depth image, after Khoshelham & Elberink."""
    z = _prepare(depth_m, intrinsics, rng)
    with np.errstate(invalid="ignore"):
        drop = ~(z >= params.min_range_m) | ~(z <= params.max_range_m)
        filled = np.where(np.isnan(z), np.float32(0.0), z)
        span = cv2.dilate(filled, np.ones((3, 3), np.uint8)) - cv2.erode(np.where(np.isnan(z), np.float32(1e9), z),
                                                                          np.ones((3, 3), np.uint8))
        drop |= span > np.float32(params.edge_share) * filled
    drop |= _speckle(z.shape, params.speckle_prob, rng)
    z2 = z * z
    noisy = z + np.float32(params.sigma_k_per_m) * z2 * rng.standard_normal(z.shape, dtype=np.float32)
    step = np.float32(params.resolution_k_per_m) * z2
    with np.errstate(invalid="ignore", divide="ignore"):
        noisy = np.where(step > 0, np.rint(noisy / step) * step, noisy)
    noisy[drop | np.isnan(z)] = np.nan
    return noisy.astype(np.float32, copy=False)


def incidence_deg(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Angle (degrees) between each pixel's ray and its surface normal, from the depth's
    back-projected points (central differences); NaN where a neighbour has no depth."""
    points = pixel_rays(intrinsics) * depth_m[..., None]
    du = np.full_like(points, np.nan)
    dv = np.full_like(points, np.nan)
    du[:, 1:-1] = points[:, 2:] - points[:, :-2]
    dv[1:-1] = points[2:] - points[:-2]
    normal = np.cross(du, dv)
    ray = pixel_rays(intrinsics)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs((normal * ray).sum(-1)) / (np.linalg.norm(normal, axis=-1) * np.linalg.norm(ray, axis=-1))
        return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))).astype(np.float32)


def fankhauser_tof(depth_m: np.ndarray, intrinsics: Intrinsics, params: FankhauserToFParams,
                   rng: np.random.Generator) -> np.ndarray:
    """Measured depth (float32 m, NaN = none) of an ideal depth image, after Fankhauser et al.'s ToF model."""
    z = _prepare(depth_m, intrinsics, rng)
    height, width = z.shape
    if params.lateral_sigma_px > 0:  # each pixel reads its depth at a displaced, interpolated position
        u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
        shift = rng.standard_normal((2, height, width), dtype=np.float32) * np.float32(params.lateral_sigma_px)
        filled = np.where(np.isnan(z), np.float32(0.0), z)
        z = cv2.remap(filled, u + shift[0], v + shift[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        valid = cv2.remap(np.isfinite(depth_m).astype(np.float32), u + shift[0], v + shift[1], cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
        z[valid < 0.999] = np.nan  # a lookup that touches a no-return pixel has none
    theta = incidence_deg(z, intrinsics)
    with np.errstate(invalid="ignore"):
        drop = ~(z >= params.min_range_m) | ~(z <= params.max_range_m) | ~(theta <= params.max_incidence_deg)
        t = np.radians(np.minimum(theta, 89.0))
        a, b, c = params.sigma_mm
        sigma_mm = a + b * z + c * z * z + params.angle_mm * z**1.5 * t * t / (math.pi / 2 - t) ** 2
    drop |= _speckle(z.shape, params.speckle_prob, rng)
    noisy = z + np.float32(1e-3) * np.maximum(sigma_mm, 0.0).astype(np.float32) * rng.standard_normal(
        z.shape, dtype=np.float32)
    noisy[drop | np.isnan(z)] = np.nan
    return noisy.astype(np.float32, copy=False)
