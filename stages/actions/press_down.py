"""``press_down``: a kinematic pad presses the judged object's highest point down, towards
the container's inside, then withdraws: what a hand does to a bottle propped on the rim
or on clutter, lowering its raised end into the container.

The pad (the pusher of :mod:`stages.actions.scene`, its thin side along the press) starts
``approach_gap_m`` above the highest corner of the object's bounding boxes and moves at
``speed_m_s`` along the press direction: down, tilted ``inward_angle_rad`` from vertical
towards the container's centre. It travels the gap plus the press depth: the height of
that corner above the rim plus ``below_rim_m``, so the raised end is pushed to about
``below_rim_m`` under the rim. Then the pad is withdrawn and everything settles.

The perturbation an arm would have, each drawn per trial (world frame):

- direction: the heading towards the centre turned by ``N(0, direction_noise_rad)`` about z;
- depth: ``N(0, depth_noise_m)`` added, the depth at least 0;
- contact point: ``N(0, contact_noise_m)`` along world x and y.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from pydantic import Field

from stages.actions.base import PRIMITIVES, ActionOutcome, ActionParams, ActionScene, Primitive
from stages.actions.scene import PUSHER_HALF_SIZE_M, body_corners, drive_pusher


class PressParams(ActionParams):
    """``actions.primitives.press_down`` (metres, seconds, radians)."""

    cost_s: float = Field(4.0, ge=0.0, le=3600.0, description="effort: planning, approach, press and retreat (s)")
    speed_m_s: float = Field(0.1, gt=0.0, le=5.0, description="pad speed along the press")
    inward_angle_rad: float = Field(0.3, ge=0.0, le=math.pi / 2,
                                    description="press direction from vertical, towards the container's centre")
    below_rim_m: float = Field(0.02, ge=-1.0, le=1.0, description="depth under the rim the raised end is pressed to")
    approach_gap_m: float = Field(0.02, ge=0.0, le=1.0, description="gap between pad and object at the start")
    direction_noise_rad: float = Field(0.1, ge=0.0, le=math.pi, description="sd of the press heading about z")
    depth_noise_m: float = Field(0.02, ge=0.0, le=1.0, description="sd of the press depth")
    contact_noise_m: float = Field(0.02, ge=0.0, le=1.0, description="sd of the contact point along x and along y")


def press_down(scene: ActionScene, params: PressParams, rng: np.random.Generator) -> ActionOutcome:
    """Press the judged object's highest point down and inwards, withdraw, settle.

    Draws, in this order: direction noise, depth noise, the contact point's x and y offsets.
    """
    model, data = scene.model, scene.data
    if scene.pusher is None:
        raise ValueError("press_down needs a scene with a pusher (action_scene(..., pusher=True))")
    corners = body_corners(model, data, scene.judged_body)
    top = corners[int(np.argmax(corners[:, 2]))]
    to_centre = scene.container_centre_m - top[:2]
    heading = math.atan2(to_centre[1], to_centre[0]) if float(np.hypot(*to_centre)) > 1e-9 else 0.0
    heading += rng.normal(0.0, params.direction_noise_rad)
    depth = max(0.0, float(top[2]) - scene.rim_z_m + params.below_rim_m + rng.normal(0.0, params.depth_noise_m))
    offset = rng.normal(0.0, params.contact_noise_m, size=2)
    a = params.inward_angle_rad
    direction = np.array([math.cos(heading) * math.sin(a), math.sin(heading) * math.sin(a), -math.cos(a)])
    across = np.array([-math.sin(heading), math.cos(heading), 0.0])
    frame = np.column_stack([direction, across, np.cross(direction, across)])  # pad x (thin side) along the press
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, frame.ravel())
    contact = np.array([top[0] + offset[0], top[1] + offset[1], top[2]])
    start = contact - direction * (PUSHER_HALF_SIZE_M[0] + params.approach_gap_m)
    travel = params.approach_gap_m + depth
    status, travel_s = drive_pusher(scene, start, direction, travel, params.speed_m_s, quat)
    if status == "ok":
        status = scene.settle()
    return ActionOutcome(status, {"depth_m": depth, "heading_rad": heading, "contact_x_m": float(contact[0]),
                                  "contact_y_m": float(contact[1]), "contact_z_m": float(contact[2]),
                                  "travel_s": travel_s})


PRIMITIVES.add("press_down", Primitive(
    "press_down", PressParams, press_down,
    "a kinematic pad presses the object's highest point down and inwards, below the rim", pusher=True))
