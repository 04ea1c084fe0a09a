"""Per-episode camera viewpoints looking at the container, and the camera-inside test.

A viewpoint is sampled in spherical coordinates about a *target*: the container's
centre at mid-height plus a uniform jitter. From the episode's camera generator
(``episode_rng(seed, task + ".camera", episode)``, independent of the physics and
sensor draws), in this order:

- target jitter ``j ~ U([-target_jitter_m, target_jitter_m]^3)`` (world axes);
- distance ``r ~ U(distance_m)`` from the target, metres;
- elevation ``e ~ U(elevation_deg)``: angle of the camera above the target's horizontal
  plane (90 = straight down onto the container);
- azimuth ``a ~ U(azimuth_deg)`` about world z, measured from the container's x axis (so
  the range describes views relative to the container, whatever its yaw).

The camera sits at ``target + r (cos e cos(yaw + a), cos e sin(yaw + a), sin e)`` and
looks at the target with no roll: its x axis (image right) stays horizontal, its y axis
(image down) points downwards in the image plane. This is defined at every elevation,
straight down included.

Defaults (``params.yaml`` ``render.viewpoint``): 1.0-1.6 m away (the container, 0.35-0.65 m
wide, then spans about 200-350 px of a 640 px Kinect image, well inside its 0.5-6 m range),
45-75 degrees elevation (a Kinect on a stand above a tabletop, looking down into the
container), all azimuths, and 5 cm of target jitter so the container is not always centred.
A task may differ in some of these keys (``tasks.<task>.render.viewpoint``, read through
:meth:`stages.tasks.settings.RenderSettings.viewpoint_within`): ``clutter_placement`` looks into
its smaller bin from 0.7-1.0 m at 60-88 degrees, past the clutter piled inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import Field

from pipeline.params import FloatRange, Section


class ViewpointParams(Section):
    """``render.viewpoint``: ranges of the per-episode camera pose (metres, degrees)."""

    distance_m: FloatRange(0.0, 20.0) = (1.0, 1.6)
    elevation_deg: FloatRange(-90.0, 90.0) = (45.0, 75.0)
    azimuth_deg: FloatRange(-360.0, 360.0) = (-180.0, 180.0)
    target_jitter_m: float = Field(0.05, ge=0.0, le=5.0, description="look-at point ~ target + U([-j, j]^3)")


@dataclass(frozen=True)
class CameraPose:
    """A camera's pose in the world frame (metres).

    Attributes:
        rotation: 3x3 camera -> world rotation; its columns are the camera's x (right),
            y (down) and z (forward) axes in world coordinates.
        position: Camera centre in the world frame, (3,).
    """

    rotation: np.ndarray
    position: np.ndarray

    def world_to_camera(self) -> np.ndarray:
        """4x4 homogeneous transform mapping world points to camera-frame points."""
        out = np.eye(4)
        out[:3, :3] = self.rotation.T
        out[:3, 3] = -self.rotation.T @ self.position
        return out

    def quaternion_wxyz(self) -> tuple[float, float, float, float]:
        """The camera -> world rotation as a unit quaternion (w, x, y, z)."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(self.rotation).ravel())
        return tuple(float(q) for q in quat)  # type: ignore[return-value]


@dataclass(frozen=True)
class Viewpoint:
    """A sampled viewpoint: the pose and the values it was drawn with (world frame)."""

    pose: CameraPose
    target: np.ndarray
    distance_m: float
    elevation_deg: float
    azimuth_deg: float


def look_from(target: np.ndarray, distance_m: float, elevation_deg: float, azimuth_world_deg: float) -> CameraPose:
    """The pose of a camera ``distance_m`` from ``target`` looking at it, without roll.

    Args:
        target: Look-at point, world frame, metres.
        distance_m: Distance from the target, metres.
        elevation_deg: Angle above the target's horizontal plane, degrees.
        azimuth_world_deg: Direction of the camera from the target about world z,
            measured from world x, degrees.
    """
    e, a = math.radians(elevation_deg), math.radians(azimuth_world_deg)
    outward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    forward = -outward
    # Right is horizontal and perpendicular to the azimuth plane, so it is defined at
    # e = 90 deg too (where forward x up would vanish); down completes the frame.
    right = np.array([-math.sin(a), math.cos(a), 0.0])
    down = np.cross(forward, right)
    rotation = np.column_stack([right, down, forward])
    return CameraPose(rotation, np.asarray(target, dtype=np.float64) + distance_m * outward)


def sample_viewpoint(
    params: ViewpointParams, centre: np.ndarray, container_yaw_rad: float, rng: np.random.Generator
) -> Viewpoint:
    """Draw one viewpoint about ``centre`` (see the module docstring for the order).

    Args:
        params: The ranges.
        centre: Container centre at mid-height, world frame, metres.
        container_yaw_rad: Container yaw about world z; azimuths are relative to it.
        rng: The episode's camera generator (nothing else draws from it).
    """
    j = params.target_jitter_m
    target = np.asarray(centre, dtype=np.float64) + rng.uniform(-j, j, size=3)
    distance = float(rng.uniform(*params.distance_m))
    elevation = float(rng.uniform(*params.elevation_deg))
    azimuth = float(rng.uniform(*params.azimuth_deg))
    pose = look_from(target, distance, elevation, math.degrees(container_yaw_rad) + azimuth)
    return Viewpoint(pose, target, distance, elevation, azimuth)


def geom_containing(model: mujoco.MjModel, data: mujoco.MjData, point: np.ndarray, margin_m: float = 0.0) -> str | None:
    """The name of a geom that contains ``point`` (world frame), or None.

    Exact for boxes, spheres and planes (a point below a plane counts as inside the
    ground); other geom types use their bounding sphere, which errs on the side of
    flagging. ``margin_m`` grows every geom (a camera that close sees nothing anyway).
    """
    p = np.asarray(point, dtype=np.float64)
    for g in range(model.ngeom):
        local = data.geom_xmat[g].reshape(3, 3).T @ (p - data.geom_xpos[g])
        size, kind = model.geom_size[g], model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_PLANE:
            inside = local[2] < margin_m
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            inside = bool(np.all(np.abs(local) <= size + margin_m))
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            inside = float(np.linalg.norm(local)) <= size[0] + margin_m
        else:
            inside = float(np.linalg.norm(local)) <= model.geom_rbound[g] + margin_m
        if inside:
            return model.geom(g).name or f"geom {g}"
    return None
