"""``regrasp_and_place``: the judged object is lifted out and released again above the container.

The other objects stay where they are. A task with a ``release_again`` hook (stacking:
the placed box released afresh above the stack as it now is) releases it with that hook,
its own perturbation, and ``aim_noise_m`` is not used. Otherwise the release is the
container task's: an orientation
with roll, pitch and yaw ``~ U(tasks.<task>.orientation_rad)`` (extrinsic x-y-z), the
object's bounding sphere ``tasks.<task>.release_clearance_m`` above the rim, at rest; the
release point is the container's centre plus the arm's aim error ``N(0, aim_noise_m)``
along each world axis. A release that overlaps another object is lifted until it does
not (the task's rectification), then everything settles.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from pydantic import Field

from stages.actions.base import PRIMITIVES, ActionOutcome, ActionParams, ActionScene, Primitive

_LIFT_STEP_M = 0.02  # how far an overlapping release is raised per try
_MAX_LIFTS = 200


class RegraspParams(ActionParams):
    """``actions.primitives.regrasp_and_place`` (metres, seconds)."""

    cost_s: float = Field(12.0, ge=0.0, le=3600.0, description="effort: grasp planning, pick, carry and place (s)")
    aim_noise_m: float = Field(0.05, ge=0.0, le=10.0, description="sd of the release point about the centre, per axis")


def regrasp_and_place(scene: ActionScene, params: RegraspParams, rng: np.random.Generator) -> ActionOutcome:
    """Release the judged object again above the container and settle.

    Draws, in this order: the x and y aim errors, then roll, pitch and yaw (or, for a task
    with ``release_again``, what that hook draws).
    """
    model, data, body = scene.model, scene.data, scene.judged_body
    if scene.task.release_again is not None:
        sampled, fall_s = scene.task.release_again(model, data, scene.objects, scene.judged, scene.task_params, rng)
        return ActionOutcome(scene.settle(min_time_s=fall_s), sampled)
    task_params = scene.task_params
    aim = rng.normal(0.0, params.aim_noise_m, size=2)
    euler = rng.uniform(*task_params.orientation_rad, size=3)
    joint = model.body_jntadr[body]
    qpos, qvel = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
    geoms = range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body])
    radius = max(float(model.geom_rbound[g] + np.linalg.norm(model.geom_pos[g])) for g in geoms)
    x, y = scene.container_centre_m + aim
    z = scene.rim_z_m + radius + task_params.release_clearance_m
    data.qpos[qpos : qpos + 3] = (x, y, z)
    mujoco.mju_euler2Quat(data.qpos[qpos + 3 : qpos + 7], euler, "XYZ")
    data.qvel[qvel : qvel + 6] = 0.0
    own = set(geoms)
    others = {g for b in scene.body_ids if b != body
              for g in range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b])}
    for _ in range(_MAX_LIFTS):
        mujoco.mj_forward(model, data)
        if not any((c.geom1 in own and c.geom2 in others) or (c.geom2 in own and c.geom1 in others)
                   for c in data.contact[: data.ncon]):
            break
        data.qpos[qpos + 2] += _LIFT_STEP_M
    release_z = float(data.qpos[qpos + 2])
    fall_s = math.sqrt(2 * max(release_z - scene.rim_z_m, 1e-3) / 9.81)
    status = scene.settle(min_time_s=fall_s)
    return ActionOutcome(status, {"aim_x_m": float(aim[0]), "aim_y_m": float(aim[1]), "roll_rad": float(euler[0]),
                                  "pitch_rad": float(euler[1]), "yaw_rad": float(euler[2]),
                                  "release_z_m": release_z})


PRIMITIVES.add("regrasp_and_place", Primitive(
    "regrasp_and_place", RegraspParams, regrasp_and_place,
    "the object lifted out and released again above the container, with the task's release perturbation",
    needs=("orientation_rad", "release_clearance_m"), needs_unless="release_again"))
