"""Pinhole camera intrinsics, pixel rays, back-projection and projection.

Frames and units: the *camera frame* follows the OpenCV convention, x to the right of
the image, y down, z forward along the optical axis, in metres. Pixel coordinates
``(u, v)`` are in pixels with the centre of the top-left pixel at ``(0, 0)``, ``u``
along image columns (x) and ``v`` along rows (y). A depth image stores, per pixel, the
z coordinate of the surface point in metres (not the distance along the ray), NaN where
there is no measurement.

The module also holds :class:`ParamsModel`, the strict pydantic base of the depth
stage's parameter models, which turns validation failures into
:class:`~pipeline.errors.ConfigError`.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from pipeline.errors import ConfigError, InputError

# Kinect v1 depth (IR) camera: 640x480 with a focal length of about 580 px
# (Khoshelham & Elberink 2012; Konolige & Mihelich, "Technical description of Kinect
# calibration", ROS wiki).
KINECT_V1_WIDTH_PX = 640
KINECT_V1_HEIGHT_PX = 480
KINECT_V1_FOCAL_PX = 580.0


def _format_validation_error(model: str, exc: ValidationError) -> str:
    """One line per failing field: ``Model.field: expected ..., got VALUE``."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(part) for part in err["loc"])
        where = f"{model}.{loc}" if loc else model
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] == "value_error":
            lines.append(f"{where}: {msg}")
        else:
            lines.append(f"{where}: {msg.lower()}; got {err.get('input')!r}")
    return "; ".join(lines)


class ParamsModel(BaseModel):
    """Strict, frozen pydantic model whose validation errors are ConfigErrors.

    Unknown keys are rejected (``extra="forbid"``) and instances are immutable and
    hashable, so they can key caches (see :func:`pixel_rays`).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ConfigError(_format_validation_error(type(self).__name__, exc)) from None

    @classmethod
    def model_validate(cls, obj: Any, *args: Any, **kwargs: Any):  # type: ignore[override]
        """Validate ``obj`` like pydantic does, raising ConfigError on failure."""
        try:
            return super().model_validate(obj, *args, **kwargs)
        except ValidationError as exc:
            raise ConfigError(_format_validation_error(cls.__name__, exc)) from None


class Intrinsics(ParamsModel):
    """Pinhole intrinsics of a depth camera (no lens distortion).

    Defaults are the Kinect v1 depth camera: 640x480 px, f = 580 px, principal point at
    the image centre ((width - 1) / 2, (height - 1) / 2) in the pixel-centre convention
    of the module docstring. Leaving ``cx``/``cy`` out centres them on the given size.

    Attributes:
        width: Image width in pixels.
        height: Image height in pixels.
        fx: Focal length along x (columns) in pixels.
        fy: Focal length along y (rows) in pixels.
        cx: Principal point column in pixels, in [0, width - 1].
        cy: Principal point row in pixels, in [0, height - 1].
    """

    width: int = Field(KINECT_V1_WIDTH_PX, gt=0, le=16384)
    height: int = Field(KINECT_V1_HEIGHT_PX, gt=0, le=16384)
    fx: float = Field(KINECT_V1_FOCAL_PX, gt=0.0, allow_inf_nan=False)
    fy: float = Field(KINECT_V1_FOCAL_PX, gt=0.0, allow_inf_nan=False)
    cx: float = Field(None, allow_inf_nan=False)  # type: ignore[assignment]
    cy: float = Field(None, allow_inf_nan=False)  # type: ignore[assignment]

    @model_validator(mode="before")
    @classmethod
    def _centre_principal_point(cls, data: Any) -> Any:
        # A principal point left out means "the centre of the image actually given".
        if isinstance(data, dict):
            data = dict(data)
            for key, size_key, default in (("cx", "width", KINECT_V1_WIDTH_PX),
                                           ("cy", "height", KINECT_V1_HEIGHT_PX)):
                if data.get(key) is None:
                    size = data.get(size_key, default)
                    if isinstance(size, (int, float)):
                        data[key] = (size - 1) / 2.0
        return data

    @model_validator(mode="after")
    def _principal_point_inside(self) -> "Intrinsics":
        for key, size_key in (("cx", "width"), ("cy", "height")):
            value, size = getattr(self, key), getattr(self, size_key)
            if not 0.0 <= value <= size - 1:
                raise ValueError(
                    f"{key}: expected a principal point inside the image, "
                    f"0 <= {key} <= {size_key} - 1 = {size - 1} px, got {value!r}"
                )
        return self

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)`` in pixels, as numpy orders it."""
        return (self.height, self.width)

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K (pixels), float64."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def check_depth_image(depth_m: np.ndarray, intrinsics: Intrinsics, name: str = "depth_m") -> np.ndarray:
    """Validate a depth image against the intrinsics and return it as float32.

    Args:
        depth_m: (height, width) depth in metres; NaN (or +inf) where there is no surface.
        intrinsics: Camera whose image size the array must have.
        name: Argument name used in error messages.

    Returns:
        The image as a float32 array (a view when it already is one), +inf mapped to NaN.

    Raises:
        InputError: Wrong shape or type, or a finite depth <= 0 (invalid pixels must be NaN).
    """
    arr = np.asarray(depth_m)
    if arr.shape != intrinsics.shape:
        raise InputError(f"{name}: expected shape (height, width) = {intrinsics.shape}, got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise InputError(
            f"{name}: expected a float depth image in metres (NaN = invalid), got dtype {arr.dtype}; "
            "convert millimetre images with from_millimetres_u16"
        )
    arr = arr.astype(np.float32, copy=False)
    with np.errstate(invalid="ignore"):
        bad = int(np.count_nonzero(arr <= 0.0))
    if bad:
        raise InputError(f"{name}: expected depths > 0 m with NaN for invalid pixels, got {bad} pixels <= 0")
    if np.isinf(arr).any():
        arr = np.where(np.isinf(arr), np.float32(np.nan), arr)
    return arr


@lru_cache(maxsize=16)
def pixel_rays(intrinsics: Intrinsics) -> np.ndarray:
    """Ray direction of every pixel in the camera frame, scaled to unit z.

    A pixel ``(u, v)`` looks along ``((u - cx) / fx, (v - cy) / fy, 1)``, so the
    surface point of a depth-image pixel is ``depth * ray``. The directions are not
    unit vectors; divide by their norm for that.

    Args:
        intrinsics: Camera intrinsics.

    Returns:
        Read-only float32 array of shape (height, width, 3), cached per intrinsics.
    """
    u = (np.arange(intrinsics.width, dtype=np.float64) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height, dtype=np.float64) - intrinsics.cy) / intrinsics.fy
    rays = np.empty((intrinsics.height, intrinsics.width, 3), dtype=np.float32)
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    rays.setflags(write=False)
    return rays


def backproject(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Organised point cloud of a depth image, in the camera frame.

    Args:
        depth_m: (height, width) depth (z) in metres, NaN for invalid pixels.
        intrinsics: Camera intrinsics.

    Returns:
        float32 array (height, width, 3) of points in metres; NaN rows where the depth
        is NaN.
    """
    depth = check_depth_image(depth_m, intrinsics)
    return pixel_rays(intrinsics) * depth[..., None]


def project(points_m: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Project camera-frame points to pixel coordinates.

    Args:
        points_m: (..., 3) points in the camera frame, metres.
        intrinsics: Camera intrinsics.

    Returns:
        ``(uv_px, z_m)``: (..., 2) float64 pixel coordinates ``(u, v)`` and (...,) depths.
        Points at or behind the camera (z <= 0) get NaN coordinates. Points outside
        the image are not clipped.

    Raises:
        InputError: The last axis is not of length 3.
    """
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.ndim < 1 or pts.shape[-1] != 3:
        raise InputError(f"points_m: expected shape (..., 3), got {pts.shape}")
    z = pts[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = np.where(z > 0.0, 1.0 / z, np.nan)
    uv = np.empty(pts.shape[:-1] + (2,), dtype=np.float64)
    uv[..., 0] = intrinsics.fx * pts[..., 0] * inv_z + intrinsics.cx
    uv[..., 1] = intrinsics.fy * pts[..., 1] * inv_z + intrinsics.cy
    return uv, z
