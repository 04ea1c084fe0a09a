"""The ``container_distance`` input channel: where each measured point lies against the container's inner box.

The *container frame* (:mod:`schemas.placement`) has its origin at the centre of the
inner floor surface, x and y along the inner length L and width W, z up; the inner box
is ``|x| <= L/2, |y| <= W/2, 0 <= z <= H`` with H the rim height. For the point ``p``
that a pixel's depth back-projects to, the channel holds

    d(p) = max(|x| - L/2, |y| - W/2, z - H)      (metres)

normalised to ``clip(d / scale_m, -1, 1)``: negative between the walls and below the rim,
positive outside them or above the rim, 0 on the walls and the rim plane. Pixels without
a depth read +1 (nothing inside there). The placement tasks' success rule is a point in
this box (SPEC A1, A2), so the channel shows a classifier the box the bitmap and Sobel
channels only imply; the crop already relies on the same known container pose.

The values come from the metric depth, not from the B-bit bitmap, so they are not
quantised to its 2.3 mm steps: the rim decision of ``clutter_placement`` turns on a few
millimetres.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from stages.depth.camera import Intrinsics, project

CONTAINER_DISTANCE = "container_distance"
DEFAULT_SCALE_M = 0.1  # d = +-10 cm maps to +-1: the bottle's size, the range that decides a placement
# The episodes-table columns (schemas.placement) of ContainerBox's fields, in field order.
BOX_COLUMNS = ("container_x_m", "container_y_m", "container_floor_z_m", "container_yaw_rad", "container_inner_x_m",
               "container_inner_y_m", "container_height_m")


class ContainerBox(NamedTuple):
    """The container's inner box: pose in the world frame and inner size (metres, radians)."""

    x_m: float          # centre of the inner floor surface, world x
    y_m: float          # world y
    floor_z_m: float    # world z of the inner floor surface
    yaw_rad: float      # about world z
    inner_x_m: float    # L, along the container's x
    inner_y_m: float    # W, along its y
    height_m: float     # H, inner floor surface to rim

    @classmethod
    def from_row(cls, row: dict) -> "ContainerBox":
        """The box of an episodes-table row (the ``container_*`` columns of :data:`schemas.placement`)."""
        return cls(*(row[column] for column in BOX_COLUMNS))

    def world_to_container(self) -> np.ndarray:
        """The 4x4 rigid transform from world coordinates to the container frame."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        out = np.eye(4)
        out[:3, :3] = [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]  # R(yaw)^T
        out[:3, 3] = -out[:3, :3] @ np.array([self.x_m, self.y_m, self.floor_z_m])
        return out


def outer_box_px(box: ContainerBox, wall_m: float, rotation: np.ndarray, position: np.ndarray,
                 intrinsics: Intrinsics) -> tuple[float, float, float, float]:
    """(u_min, v_min, u_max, v_max) of the container's outer box (walls ``wall_m`` thick, from the
    ground to the rim) seen by a camera at ``position`` with camera -> world ``rotation``,
    pixels; the whole image when a corner lies behind the camera."""
    c, s = math.cos(box.yaw_rad), math.sin(box.yaw_rad)
    hx, hy = box.inner_x_m / 2 + wall_m, box.inner_y_m / 2 + wall_m
    top = wall_m + box.height_m
    local = np.array([[sx * hx, sy * hy, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, top)])
    world = local @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    world[:, :2] += (box.x_m, box.y_m)
    uv, z = project((world - position) @ rotation, intrinsics)
    if np.any(z <= 0):
        return (0.0, 0.0, float(intrinsics.width - 1), float(intrinsics.height - 1))
    return (float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max()))


def container_distance(depth_mm: np.ndarray, camera_to_world: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                       origin_px: tuple[int, int], box: ContainerBox, scale_m: float = DEFAULT_SCALE_M) -> np.ndarray:
    """The channel (module docstring) of a uint16 millimetre depth window, float32 in [-1, 1].

    Args:
        depth_mm: (h, w) depth z in millimetres, 0 = none; may be a window of a larger image.
        camera_to_world: 4x4 pose of the camera (OpenCV axes) in the world frame.
        fx, fy, cx, cy: Intrinsics of the full image, pixels.
        origin_px: (u, v) of the window's top-left pixel in the full image.
        box: The container's inner box.
        scale_m: The distance that maps to +-1.
    """
    container_from_camera = box.world_to_container() @ camera_to_world
    rotation, translation = container_from_camera[:3, :3], container_from_camera[:3, 3]
    h, w = depth_mm.shape
    x = (np.arange(origin_px[0], origin_px[0] + w) - cx) / fx
    y = (np.arange(origin_px[1], origin_px[1] + h) - cy) / fy
    depth_m = depth_mm.astype(np.float32) * np.float32(1e-3)
    half = (box.inner_x_m / 2.0, box.inner_y_m / 2.0)
    distance = None
    for axis in range(3):
        # p_axis = depth * (R[axis] . (x, y, 1)) + t[axis], separable in u and v.
        r = rotation[axis]
        along = (r[0] * x + r[2]).astype(np.float32)[None, :] + (r[1] * y).astype(np.float32)[:, None]
        p = along * depth_m + np.float32(translation[axis])
        term = np.abs(p) - np.float32(half[axis]) if axis < 2 else p - np.float32(box.height_m)
        distance = term if distance is None else np.maximum(distance, term)
    out = np.clip(distance / np.float32(scale_m), -1.0, 1.0).astype(np.float32)
    out[depth_mm == 0] = 1.0
    return out


def bitmap_channels(channels: tuple[str, ...]) -> tuple[str, ...]:
    """``channels`` without ``container_distance``: those :func:`stages.depth.sobel.network_channels` computes."""
    return tuple(c for c in channels if c != CONTAINER_DISTANCE)


def with_container_distance(inputs: np.ndarray, channels: tuple[str, ...], distance: np.ndarray) -> np.ndarray:
    """The (len(channels), H, W) input: ``inputs`` (the :func:`bitmap_channels`) with the
    (H, W) ``distance`` image put in ``container_distance``'s place of ``channels``."""
    return np.insert(inputs, channels.index(CONTAINER_DISTANCE), distance, axis=0)
