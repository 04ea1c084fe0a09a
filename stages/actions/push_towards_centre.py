"""``push_towards_centre``: a kinematic pusher moves the judged object horizontally towards
the container's centre.

The pusher (a mocap box pad, :mod:`stages.actions.scene`) starts behind the object, on
the side away from the container's centre, ``approach_gap_m`` from the back of the
object's bounding box, at ``contact_below_top_m`` below the object's highest point (the
part a wrist reaches over the rim), and moves at ``speed_m_s`` along the push direction
for the gap plus the push distance, so the object's back is pushed by about that
distance. Then the pusher is withdrawn and everything settles.

The perturbation an arm would have, each drawn per trial (world frame):

- direction: towards the centre, turned by ``N(0, direction_noise_rad)`` about z;
- distance: ``distance_fraction`` times the object's horizontal distance to the centre,
  plus ``N(0, distance_noise_m)``, at least 0;
- contact point: ``N(0, lateral_noise_m)`` across the push, ``N(0, height_noise_m)`` in z.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from pydantic import Field

from stages.actions.base import PRIMITIVES, ActionOutcome, ActionParams, ActionScene, Primitive
from stages.actions.scene import PUSHER_HALF_SIZE_M, body_corners, drive_pusher


class PushParams(ActionParams):
    """``actions.primitives.push_towards_centre`` (metres, seconds, radians)."""

    cost_s: float = Field(6.0, ge=0.0, le=3600.0, description="effort: planning, approach, push and retreat (s)")
    speed_m_s: float = Field(0.2, gt=0.0, le=5.0, description="pusher speed along the push")
    distance_fraction: float = Field(1.0, ge=0.0, le=3.0,
                                     description="push distance as a share of the object's distance to the centre")
    approach_gap_m: float = Field(0.02, ge=0.0, le=1.0, description="gap between pad and object at the start")
    contact_below_top_m: float = Field(0.05, ge=0.0, le=1.0, description="pad centre below the object's highest point")
    direction_noise_rad: float = Field(0.1, ge=0.0, le=math.pi, description="sd of the push direction about z")
    distance_noise_m: float = Field(0.03, ge=0.0, le=1.0, description="sd of the push distance")
    lateral_noise_m: float = Field(0.02, ge=0.0, le=1.0, description="sd of the contact point across the push")
    height_noise_m: float = Field(0.02, ge=0.0, le=1.0, description="sd of the contact point's height")


def push_towards_centre(scene: ActionScene, params: PushParams, rng: np.random.Generator) -> ActionOutcome:
    """Push the judged object towards the container's centre, withdraw, settle.

    Draws, in this order: direction noise, distance noise, lateral and height offsets.
    """
    model, data = scene.model, scene.data
    if scene.pusher is None:
        raise ValueError("push_towards_centre needs a scene with a pusher (action_scene(..., pusher=True))")
    centre = data.xipos[scene.judged_body].copy()
    to_centre = scene.container_centre_m - centre[:2]
    distance_to_centre = float(np.hypot(*to_centre))
    heading = math.atan2(to_centre[1], to_centre[0]) if distance_to_centre > 1e-9 else 0.0
    heading += rng.normal(0.0, params.direction_noise_rad)
    distance = max(0.0, params.distance_fraction * distance_to_centre + rng.normal(0.0, params.distance_noise_m))
    lateral, height = rng.normal(0.0, params.lateral_noise_m), rng.normal(0.0, params.height_noise_m)
    along, across = np.array([math.cos(heading), math.sin(heading)]), np.array([-math.sin(heading), math.cos(heading)])
    corners = body_corners(model, data, scene.judged_body)
    back = float(np.max((corners[:, :2] - centre[:2]) @ -along))
    top, bottom = float(corners[:, 2].max()), float(corners[:, 2].min())
    z = float(np.clip(top - params.contact_below_top_m + height, bottom + PUSHER_HALF_SIZE_M[2], top))
    start = centre[:2] - along * (back + PUSHER_HALF_SIZE_M[0] + params.approach_gap_m) + across * lateral
    travel = params.approach_gap_m + distance
    quat = np.empty(4)
    mujoco.mju_euler2Quat(quat, [0.0, 0.0, heading], "XYZ")
    status, travel_s = drive_pusher(scene, np.array([*start, z]), np.array([*along, 0.0]), travel, params.speed_m_s, quat)
    if status == "ok":
        status = scene.settle()
    return ActionOutcome(status, {"distance_m": distance, "heading_rad": heading, "lateral_m": lateral,
                                  "contact_z_m": z, "travel_s": travel_s})


PRIMITIVES.add("push_towards_centre", Primitive(
    "push_towards_centre", PushParams, push_towards_centre,
    "a kinematic pusher moves the object horizontally towards the container's centre", pusher=True))
