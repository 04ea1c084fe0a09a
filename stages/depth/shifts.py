"""Sensor shifts: what differs between the frames a model trains on and those a robot takes.

A *shift* is one family of differences, with a magnitude; every draw comes from the
generator passed in. Render-time shifts change the frames (``render`` and the robustness
suite's ``render_shifts`` apply them): ``calibration``, ``noise``, ``camera_motion`` and
``occluder``. Preprocessing shifts change what the preprocessing believes about the scene:
``container_pose`` and ``intrinsics``. The same functions, with wider ranges, randomise the
training frames (:class:`stages.imaging.params.RandomiseParams`).

The magnitudes and their grounds:

- ``calibration``: each frame's depth scaled by ``U[1 - s, 1 + s]`` and offset by
  ``U[-o, o]``, the before and after frames independently. A structured-light sensor's
  depth-from-disparity constants drift with temperature and warm-up (Fiedler and Müller,
  "Impact of thermal and environmental conditions on the Kinect sensor", 2012, measured
  depth changes of about 1 % over the warm-up) and differ from unit to unit by a few
  percent before calibration (Herrera, Kannala and Heikkilä, "Joint depth and color
  camera calibration with distortion correction", PAMI 2012). Default: 2 %, 5 mm.
- ``noise``: another sensor's noise model (:mod:`stages.depth.sensor_recipes`) in place of
  the Kinect v1 model the models were trained on, with its own dropout.
- ``camera_motion``: the frame before the release taken from a camera moved by up to
  ``t`` along each axis and turned by up to ``r`` about each of its axes: a robot's
  camera re-positioned, or an arm-mounted one after the arm moved. Default: 1 cm, 1 deg.
- ``occluder``: the robot's gripper and arm in the frame before the release: a box at the
  release point, a wrist above it and a forearm reaching in level from the far side of the
  scene, all opaque to the sensor.
- ``container_pose``: the container pose the crop and the ``container_distance`` channel
  use is an estimate: off by up to ``p`` in x and y and ``y`` in yaw (a fiducial or a
  model-based pose estimator's error on a bin at about 1 m). Default: 1 cm, 2 deg.
- ``intrinsics``: the preprocessing back-projects with focal lengths off by up to ``f``
  (a share) and a principal point off by up to ``c`` pixels; an uncalibrated Kinect's
  factory intrinsics differ by a few percent (Smisek, Jancosek and Pajdla, "3D with
  Kinect", 2011). Default: 2 %, 5 px.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field

from stages.depth.camera import Intrinsics, ParamsModel, pixel_rays
from stages.depth.container_frame import ContainerBox
from stages.depth.sensor_recipes import FankhauserToFParams, KhoshelhamElberinkParams, Recipe
from stages.depth.viewpoint import CameraPose

CLEAN = "clean"  # the suite's reference family: no shift at all
RENDER_KINDS = ("calibration", "noise", "camera_motion", "occluder")
PREPROCESS_KINDS = ("container_pose", "intrinsics")


class CalibrationShift(ParamsModel):
    """Each frame's depth scaled and offset, the two frames of a view independently."""

    kind: Literal["calibration"] = "calibration"
    enabled: bool = True
    scale_share: float = Field(0.02, ge=0.0, le=0.2, description="depth x U[1 - s, 1 + s]")
    offset_m: float = Field(0.005, ge=0.0, le=0.1, description="depth + U[-o, o], metres")


class NoiseShift(ParamsModel):
    """Another sensor's noise model in place of the Kinect v1 model."""

    kind: Literal["noise"] = "noise"
    enabled: bool = True
    recipe: Recipe = "khoshelham_elberink"
    khoshelham_elberink: KhoshelhamElberinkParams = KhoshelhamElberinkParams()
    fankhauser_tof: FankhauserToFParams = FankhauserToFParams()


class CameraMotionShift(ParamsModel):
    """The frame before the release from a moved camera."""

    kind: Literal["camera_motion"] = "camera_motion"
    enabled: bool = True
    translation_m: float = Field(0.01, ge=0.0, le=0.5, description="up to this along each world axis, metres")
    rotation_deg: float = Field(1.0, ge=0.0, le=30.0, description="up to this about each camera axis, degrees")


class OccluderShift(ParamsModel):
    """The gripper (a box at the release point) and the arm (a wrist and a level forearm) in the frame before."""

    kind: Literal["occluder"] = "occluder"
    enabled: bool = True
    gripper_m: tuple[float, float, float] = Field((0.1, 0.1, 0.12), description="gripper box size, metres")
    arm_width_m: float = Field(0.07, gt=0.0, le=1.0, description="the link's square section, metres")
    arm_length_m: float = Field(0.6, ge=0.0, le=5.0, description="the forearm's length from the wrist, metres")


class ContainerPoseShift(ParamsModel):
    """The container pose the crop and ``container_distance`` use, off by a pose estimate's error."""

    kind: Literal["container_pose"] = "container_pose"
    enabled: bool = True
    position_m: float = Field(0.01, ge=0.0, le=0.5, description="up to this in world x and y, metres")
    yaw_deg: float = Field(2.0, ge=0.0, le=45.0, description="up to this in yaw, degrees")


class IntrinsicsShift(ParamsModel):
    """The intrinsics the preprocessing believes, off by an uncalibrated camera's error."""

    kind: Literal["intrinsics"] = "intrinsics"
    enabled: bool = True
    focal_share: float = Field(0.02, ge=0.0, le=0.3, description="fx, fy x U[1 - f, 1 + f] each")
    principal_px: float = Field(5.0, ge=0.0, le=100.0, description="cx, cy + U[-c, c] each, pixels")


Shift = Annotated[Union[CalibrationShift, NoiseShift, CameraMotionShift, OccluderShift, ContainerPoseShift,
                        IntrinsicsShift], Field(discriminator="kind")]


def draw_calibration(scale_share: float, offset_m: float, rng: np.random.Generator) -> tuple[float, float]:
    """(scale, offset in metres) of one frame."""
    return float(rng.uniform(1.0 - scale_share, 1.0 + scale_share)), float(rng.uniform(-offset_m, offset_m))


def apply_calibration(depth_m: np.ndarray, scale: float, offset_m: float) -> np.ndarray:
    """``depth * scale + offset`` where there is a depth (float32, NaN stays NaN)."""
    return (depth_m * np.float32(scale) + np.float32(offset_m)).astype(np.float32, copy=False)


def rotation_matrix(vector: np.ndarray) -> np.ndarray:
    """The rotation matrix of a rotation vector (radians), by Rodrigues' formula."""
    angle = float(np.linalg.norm(vector))
    if angle == 0.0:
        return np.eye(3)
    k = np.asarray(vector, dtype=np.float64) / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * cross @ cross


def draw_motion(translation_m: float, rotation_deg: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A camera motion: a translation of up to ``translation_m`` along each world axis (metres)
    and a rotation vector of up to ``rotation_deg`` about each camera axis (radians)."""
    return rng.uniform(-translation_m, translation_m, size=3), np.radians(rng.uniform(-rotation_deg, rotation_deg, size=3))


def move(pose: CameraPose, translation_m: np.ndarray, rotation_rad: np.ndarray) -> CameraPose:
    """``pose`` turned by ``rotation_rad`` about its own axes and moved by ``translation_m`` (world)."""
    return CameraPose(pose.rotation @ rotation_matrix(rotation_rad), np.asarray(pose.position, dtype=np.float64) + translation_m)


def occluder_boxes(release_m: tuple[float, float, float], shift: OccluderShift,
                   camera_m: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The gripper, its wrist and the arm's forearm as world-axis-aligned boxes (centre, half
    extents; metres): the gripper box on the release point, a wrist of the link's section
    rising ``gripper`` height above it, and the forearm, level, from the wrist's top along the
    world axis (x or y) that points most directly away from the camera ``camera_m``, so the
    arm reaches in from the far side of the scene and never holds the camera."""
    x, y, z = release_m
    gx, gy, gz = (s / 2.0 for s in shift.gripper_m)
    gripper = (np.array([x, y, z + gz]), np.array([gx, gy, gz]))
    half = shift.arm_width_m / 2.0
    top = z + 2 * gz
    wrist = (np.array([x, y, top + gz]), np.array([half, half, gz]))
    if shift.arm_length_m <= 0:
        return [gripper, wrist]
    away = np.array([x - camera_m[0], y - camera_m[1]])
    axis = int(np.argmax(np.abs(away)))
    sign = 1.0 if away[axis] >= 0 else -1.0
    centre = np.array([x, y, top + 2 * gz - half])
    centre[axis] += sign * shift.arm_length_m / 2.0
    extent = np.array([half, half, half])
    extent[axis] = shift.arm_length_m / 2.0
    return [gripper, wrist, (centre, extent)]


def _window(pose: CameraPose, intrinsics: Intrinsics, centre: np.ndarray, half: np.ndarray) -> tuple[int, ...] | None:
    """(v0, v1, u0, u1) of the pixels a box can cover: its corners' projections, widened by a
    pixel; the whole image when a corner lies behind the camera, None when the box does."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    camera = (centre + signs * half - np.asarray(pose.position, dtype=np.float64)) @ pose.rotation
    if (camera[:, 2] <= 0).all():
        return None
    if (camera[:, 2] <= 1e-6).any():
        return 0, intrinsics.height, 0, intrinsics.width
    u = intrinsics.fx * camera[:, 0] / camera[:, 2] + intrinsics.cx
    v = intrinsics.fy * camera[:, 1] / camera[:, 2] + intrinsics.cy
    u0, u1 = max(int(math.floor(u.min())) - 1, 0), min(int(math.ceil(u.max())) + 2, intrinsics.width)
    v0, v1 = max(int(math.floor(v.min())) - 1, 0), min(int(math.ceil(v.max())) + 2, intrinsics.height)
    return (v0, v1, u0, u1) if u0 < u1 and v0 < v1 else None


def box_depth(pose: CameraPose, intrinsics: Intrinsics, boxes: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Depth z (metres, float32, +inf where no box is hit) of world-axis-aligned boxes seen from
    ``pose``: the slab test of the rays of the pixels each box's projection can cover. A box
    that holds the camera hides nothing."""
    out = np.full(intrinsics.shape, np.inf, dtype=np.float32)
    origin = np.asarray(pose.position, dtype=np.float64)
    x = ((np.arange(intrinsics.width) - intrinsics.cx) / intrinsics.fx).astype(np.float32)
    y = ((np.arange(intrinsics.height) - intrinsics.cy) / intrinsics.fy).astype(np.float32)
    rotation = pose.rotation.astype(np.float32)
    for centre, half in boxes:
        window = _window(pose, intrinsics, centre, half)
        if window is None:
            continue
        v0, v1, u0, u1 = window
        t_near = np.full((v1 - v0, u1 - u0), -np.inf, dtype=np.float32)
        t_far = np.full((v1 - v0, u1 - u0), np.inf, dtype=np.float32)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for k in range(3):  # the slabs of world axis k; the ray's direction, z_cam = 1, is separable in u, v
                direction = rotation[k, 0] * x[None, u0:u1] + rotation[k, 1] * y[v0:v1, None] + rotation[k, 2]
                inverse = np.float32(1.0) / direction
                a = np.float32(centre[k] - half[k] - origin[k]) * inverse
                b = np.float32(centre[k] + half[k] - origin[k]) * inverse
                np.maximum(t_near, np.minimum(a, b), out=t_near)
                np.minimum(t_far, np.maximum(a, b), out=t_far)
            hit = (t_near <= t_far) & (t_near > 0)
        window_out = out[v0:v1, u0:u1]
        np.copyto(window_out, np.minimum(window_out, t_near), where=hit)
    return out


def believed_box(box: ContainerBox, position_m: float, yaw_deg: float, rng: np.random.Generator) -> ContainerBox:
    """``box`` moved by up to ``position_m`` in world x and y and turned by up to ``yaw_deg`` (draws: x, y, yaw)."""
    dx, dy = rng.uniform(-position_m, position_m, size=2)
    dyaw = math.radians(float(rng.uniform(-yaw_deg, yaw_deg)))
    return box._replace(x_m=box.x_m + float(dx), y_m=box.y_m + float(dy), yaw_rad=box.yaw_rad + dyaw)


def believed_intrinsics(intrinsics: Intrinsics, focal_share: float, principal_px: float,
                        rng: np.random.Generator) -> Intrinsics:
    """``intrinsics`` with fx, fy scaled by up to ``focal_share`` and cx, cy moved by up to
    ``principal_px``, kept inside the image (draws: fx, fy, cx, cy)."""
    fx, fy = (f * float(rng.uniform(1.0 - focal_share, 1.0 + focal_share)) for f in (intrinsics.fx, intrinsics.fy))
    cx = min(max(intrinsics.cx + float(rng.uniform(-principal_px, principal_px)), 0.0), intrinsics.width - 1.0)
    cy = min(max(intrinsics.cy + float(rng.uniform(-principal_px, principal_px)), 0.0), intrinsics.height - 1.0)
    return intrinsics.model_copy(update={"fx": fx, "fy": fy, "cx": cx, "cy": cy})
