"""An episode's final scene for a primitive, with the kinematic pusher when it needs one,
and the object rows of the state a primitive leaves (by the task's own ``rest_rows``).

The pusher is a mocap box added to the task's own scene before it is compiled (the
task's ``final_spec``, the spec its ``final_scene`` compiles), then the objects are posed
at rest as ``final_scene`` poses them. Its collision bits make it touch the objects only:
it passes through the container and the ground (an arm reaching over a wall, not
modelled), so it pushes wherever the objects are.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from stages.actions.base import ActionScene
from stages.tasks.base import Task
from stages.tasks.physics import PhysicsParams, pose_at_rest

PUSHER_HALF_SIZE_M = (0.01, 0.04, 0.02)  # the pad: thickness along the push, width, height (half sizes)
PUSHER_HIDDEN_M = (0.0, 0.0, -10.0)  # where the pusher waits: under the ground, touching nothing
_PUSHER_CONTYPE = 2  # only the objects' geoms get this bit in their conaffinity


def pusher_scene(task: Task, episode: dict, objects: list[dict], physics: PhysicsParams) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The task's final scene plus the mocap pusher (body ``pusher``, geom ``pusher/pad``), at rest."""
    if task.final_spec is None:
        raise ValueError(f"task {task.name!r} has no final_spec: a pusher cannot be added to its scene")
    spec = task.final_spec(episode, objects, physics)
    for geom in spec.geoms:
        if geom.name.startswith("o"):
            geom.conaffinity |= _PUSHER_CONTYPE
    body = spec.worldbody.add_body(name="pusher", mocap=True, pos=list(PUSHER_HIDDEN_M))
    body.add_geom(name="pusher/pad", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(PUSHER_HALF_SIZE_M),
                  contype=_PUSHER_CONTYPE, conaffinity=0, rgba=[0.9, 0.5, 0.1, 1.0])
    model = spec.compile()
    data = mujoco.MjData(model)
    pose_at_rest(model, data, objects)
    return model, data


def action_scene(task: Task, task_params: Any, physics: PhysicsParams, episode: dict, objects: list[dict],
                 judged: int, pusher: bool = False) -> ActionScene:
    """The scene of ``episode`` at rest (the task's ``final_scene``; with the pusher, its
    ``final_spec`` plus the pusher), for acting on object ``judged``."""
    if pusher:
        model, data = pusher_scene(task, episode, objects, physics)
        pusher_id = int(model.body_mocapid[model.body("pusher").id])
    else:
        model, data = task.final_scene(episode, objects, physics)
        pusher_id = None
    body_ids = [model.body(f"o{i}").id for i in range(len(objects))]
    return ActionScene(task, task_params, physics, model, data, episode, objects, judged, body_ids, pusher_id)


_INSTABILITY = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                      mujoco.mjtWarning.mjWARN_BADQACC))


def drive_pusher(scene: ActionScene, start: np.ndarray, direction: np.ndarray, travel_m: float, speed_m_s: float,
                 quat_wxyz: np.ndarray) -> tuple[str, float]:
    """Drive the pusher from ``start`` along the unit ``direction`` (world frame) for ``travel_m``
    at ``speed_m_s``, one simulation step per position, then hide it again.

    ``quat_wxyz`` is the pad's orientation throughout. Returns the status (``ok``, or
    ``diverged`` where MuJoCo flagged a bad state) and the time the motion took (s). The
    caller settles the scene afterwards.
    """
    model, data, pusher = scene.model, scene.data, scene.pusher
    if pusher is None:
        raise ValueError("the scene has no pusher (action_scene(..., pusher=True))")
    steps = max(1, math.ceil(travel_m / (speed_m_s * model.opt.timestep)))
    data.mocap_quat[pusher] = quat_wxyz
    status = "ok"
    for k in range(steps + 1):
        data.mocap_pos[pusher] = start + direction * travel_m * k / steps
        mujoco.mj_step(model, data)
        if any(data.warning.number[w] for w in _INSTABILITY):
            status = "diverged"
            break
    data.mocap_pos[pusher] = PUSHER_HIDDEN_M
    return status, (steps + 1) * model.opt.timestep


def body_corners(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> np.ndarray:
    """World corners (8 k, 3) of the bounding boxes of a body's geoms (each in its geom frame)."""
    corners = []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    for g in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body]):
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        local = centre + signs * half
        corners.append(data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T)
    return np.concatenate(corners)


def state_rows(scene: ActionScene) -> list[dict]:
    """The object rows as the scene now is, tabulated by the task's own ``rest_rows``
    (``final_*`` poses, speeds, contacts at rest; the other columns kept)."""
    if scene.task.rest_rows is None:
        raise ValueError(f"task {scene.task.name!r} has no rest_rows: what an action leaves cannot be tabulated")
    return scene.task.rest_rows(scene.model, scene.data, scene.objects)
