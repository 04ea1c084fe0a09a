"""Depth image -> height bitmap in the tabletop frame, cropped around the container (SPEC A5).

The *tabletop frame* is the task's world frame (z up, the table or ground at z = 0). A
pixel's height is the z coordinate of its back-projected point,
``Z = r_z . (depth * ray) + t_z`` with ``r_z`` the third row of the camera -> world
rotation and ``t_z`` the camera's height; ``r_z . ray`` is separable in (u, v), so the
height image costs two multiply-adds per pixel. Heights in ``z_range_m`` map linearly
to intensities 0 .. 2^B - 1 at the bit depth B (clipped outside it); pixels without a
depth (and so the removed ground plane) take intensity 0, the same as the table.

The crop is a rectangle with the output's aspect ratio, centred on the projected
container box and ``1 + 2 * crop_margin`` times its larger side; parts outside the
image are zero (no depth). It is resized to ``output_px`` with area averaging for
intensities and nearest-neighbour for label images.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np
from pydantic import Field, model_validator

from pipeline.params import FloatRange, Section


class BitmapParams(Section):
    """``preprocess.bitmap``: height-to-intensity mapping and the crop (metres, pixels)."""

    bit_depth: int = Field(8, ge=2, le=16, description="B: intensities 0 .. 2^B - 1 (uint8 up to 8, else uint16)")
    z_range_m: FloatRange(-10.0, 10.0) = (0.0, 0.6)
    crop_margin: float = Field(0.15, ge=0.0, le=5.0, description="added on each side, as a share of the box size")
    output_px: tuple[int, int] = Field((128, 128), description="network input (height, width) in pixels")

    @model_validator(mode="after")
    def _check(self) -> "BitmapParams":
        lo, hi = self.z_range_m
        if not hi > lo:
            raise ValueError(f"z_range_m: expected min < max (metres), got {list(self.z_range_m)}")
        if not all(8 <= n <= 4096 for n in self.output_px):
            raise ValueError(f"output_px: expected (height, width) within 8 .. 4096 px, got {list(self.output_px)}")
        return self

    @property
    def max_value(self) -> int:
        """The largest intensity, 2^B - 1."""
        return (1 << self.bit_depth) - 1

    @property
    def dtype(self) -> np.dtype:
        """uint8 for B <= 8, else uint16."""
        return np.dtype(np.uint8 if self.bit_depth <= 8 else np.uint16)


class Crop(NamedTuple):
    """A crop rectangle in depth-image pixels (may reach outside the image)."""

    u: int
    v: int
    width: int
    height: int


def crop_around(box_px: tuple[float, float, float, float], params: BitmapParams) -> Crop:
    """The crop around a projected box ``(u_min, v_min, u_max, v_max)`` (module docstring)."""
    u0, v0, u1, v1 = box_px
    out_h, out_w = params.output_px
    side = max(u1 - u0, v1 - v0, 1.0) * (1.0 + 2.0 * params.crop_margin)
    # The larger output side gets ``side`` pixels; the other keeps the output's aspect.
    scale = side / max(out_h, out_w)
    width, height = max(int(round(out_w * scale)), 1), max(int(round(out_h * scale)), 1)
    cu, cv = (u0 + u1) / 2.0, (v0 + v1) / 2.0
    return Crop(int(round(cu - width / 2.0)), int(round(cv - height / 2.0)), width, height)


def _clip(crop: Crop, shape: tuple[int, int]) -> tuple[slice, slice, slice, slice]:
    """Source (image) and destination (crop) row and column slices of the overlap."""
    height, width = shape
    u0, v0 = max(crop.u, 0), max(crop.v, 0)
    u1, v1 = max(min(crop.u + crop.width, width), u0), max(min(crop.v + crop.height, height), v0)
    return (slice(v0, v1), slice(u0, u1), slice(v0 - crop.v, v1 - crop.v), slice(u0 - crop.u, u1 - crop.u))


def cut(image: np.ndarray, crop: Crop, fill: int = 0) -> np.ndarray:
    """``image`` inside ``crop``, with ``fill`` where the crop leaves the image."""
    src_rows, src_cols, dst_rows, dst_cols = _clip(crop, image.shape[:2])
    out = np.full((crop.height, crop.width) + image.shape[2:], fill, dtype=image.dtype)
    out[dst_rows, dst_cols] = image[src_rows, src_cols]
    return out


def height_map(
    depth_m: np.ndarray,
    camera_to_world: np.ndarray,
    fx: float, fy: float, cx: float, cy: float,
    origin_px: tuple[int, int] = (0, 0),
) -> np.ndarray:
    """Height above the table (world z, metres) of every pixel of a depth (sub-)image.

    Args:
        depth_m: (h, w) depth z in metres, NaN = none; may be a window of a larger image.
        camera_to_world: 4x4 pose of the camera in the world (inverse of world_to_camera).
        fx, fy, cx, cy: Intrinsics of the full image, pixels.
        origin_px: (u, v) of the window's top-left pixel in the full image.

    Returns:
        float32 (h, w) heights in metres, NaN where the depth is NaN.
    """
    r = camera_to_world[2, :3]
    h, w = depth_m.shape
    x = (np.arange(origin_px[0], origin_px[0] + w) - cx) / fx
    y = (np.arange(origin_px[1], origin_px[1] + h) - cy) / fy
    along = (r[0] * x + r[2]).astype(np.float32)[None, :] + (r[1] * y).astype(np.float32)[:, None]
    along *= depth_m
    along += np.float32(camera_to_world[2, 3])
    return along


def intensity(height_m: np.ndarray, params: BitmapParams) -> np.ndarray:
    """Heights (metres, NaN = none) to B-bit intensities; NaN -> 0, clipped to the range."""
    lo, hi = params.z_range_m
    scale = np.float32(params.max_value / (hi - lo))
    value = (height_m - np.float32(lo)) * scale
    np.copyto(value, np.float32(0.0), where=np.isnan(value))  # (np.nan_to_num also scans for +-inf: slower)
    np.clip(value, 0.0, params.max_value, out=value)
    value += np.float32(0.5)  # round half up: the values are >= 0, so truncation after +0.5 rounds
    return value.astype(params.dtype)


def intensity_from_mm(
    depth_mm: np.ndarray,
    camera_to_world: np.ndarray,
    fx: float, fy: float, cx: float, cy: float,
    origin_px: tuple[int, int],
    params: BitmapParams,
) -> np.ndarray:
    """:func:`intensity` of :func:`height_map` straight from a uint16 millimetre window.

    The same values (up to float32 rounding) in about half the operations: the metre
    conversion and the intensity scale are folded into the separable row and column
    factors, and 0 mm (no measurement) maps to 0 without a NaN pass.
    """
    lo, hi = params.z_range_m
    scale = params.max_value / (hi - lo)
    r = camera_to_world[2, :3]
    h, w = depth_mm.shape
    x = (np.arange(origin_px[0], origin_px[0] + w) - cx) / fx
    y = (np.arange(origin_px[1], origin_px[1] + h) - cy) / fy
    k = 1e-3 * scale  # intensity per (mm x unit ray component)
    value = (k * (r[0] * x + r[2])).astype(np.float32)[None, :] + (k * r[1] * y).astype(np.float32)[:, None]
    value *= depth_mm
    value += np.float32((camera_to_world[2, 3] - lo) * scale + 0.5)  # + 0.5: truncation below rounds
    np.clip(value, 0.0, params.max_value + 0.49, out=value)
    np.copyto(value, np.float32(0.0), where=depth_mm == 0)
    return value.astype(params.dtype)


def plane_reference(plane: tuple[float, float, float, float]) -> np.ndarray:
    """A 4x4 "camera -> tabletop" transform whose third row gives a point's height above
    ``plane`` (camera frame, unit normal towards the camera): what :func:`intensity_from_mm`
    reads as ``camera_to_world`` when the tabletop comes from a plane fitted in the frame
    itself rather than from the camera's known pose."""
    reference = np.eye(4)
    reference[2, :3], reference[2, 3] = plane[:3], plane[3]
    return reference


def resize(image: np.ndarray, params: BitmapParams, labels: bool = False) -> np.ndarray:
    """Resize a crop to ``output_px``: area averaging, or nearest-neighbour for labels."""
    out_h, out_w = params.output_px
    mode = cv2.INTER_NEAREST if labels else cv2.INTER_AREA
    return cv2.resize(image, (out_w, out_h), interpolation=mode)
