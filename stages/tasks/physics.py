"""The settle loop shared by the drop-and-rest tasks: step MuJoCo until everything rests.

An episode ends when every free body's linear and angular speed stay below thresholds
for ``rest_hold_s``, or at ``time_limit_s`` (status ``timeout``). A NaN or infinite state
ends it as ``diverged``; a body beyond the world bounds ends it as ``left_world``. Poses
are recorded at ``trajectory_hz`` for the MCAP view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import Field

from pipeline.params import Section


class PhysicsParams(Section):
    """MuJoCo integration and the rest rule (SI units)."""

    timestep_s: float = Field(0.005, gt=0.0, le=0.02, description="physics step (s)")
    integrator: str = Field("implicitfast", pattern="^(Euler|RK4|implicit|implicitfast)$")
    rest_speed_m_s: float = Field(0.02, gt=0.0, le=1.0, description="linear speed below which a body rests")
    rest_angular_speed_rad_s: float = Field(0.2, gt=0.0, le=10.0, description="angular speed threshold")
    rest_hold_s: float = Field(0.1, ge=0.0, le=2.0, description="how long every body must stay below both")
    time_limit_s: float = Field(8.0, gt=0.0, le=120.0, description="simulated time before status 'timeout'")
    check_every_steps: int = Field(5, ge=1, le=100, description="rest/divergence checks every N steps")
    trajectory_hz: float = Field(20.0, gt=0.0, le=500.0, description="pose recording rate for the MCAP view")
    world_half_extent_m: float = Field(6.0, gt=0.0, le=1000.0, description="|x|, |y| beyond this: left_world")
    friction: float = Field(0.8, ge=0.0, le=5.0, description="sliding friction coefficient of every geom")
    density_kg_m3: float = Field(500.0, gt=0.0, le=20000.0, description="density of the dropped objects")


@dataclass
class SettleOutcome:
    """How an episode ended and its recorded trajectory (poses: (T, n_bodies, 7))."""

    status: str
    time_s: float
    steps: int
    times_s: np.ndarray
    poses: np.ndarray


def free_joint_addresses(model: mujoco.MjModel, body_ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """qpos (7 each) and qvel (6 each) start addresses of the bodies' free joints."""
    qpos = np.array([model.jnt_qposadr[model.body_jntadr[b]] for b in body_ids], dtype=int)
    qvel = np.array([model.jnt_dofadr[model.body_jntadr[b]] for b in body_ids], dtype=int)
    return qpos, qvel


def _block_reader(data: mujoco.MjData, field: str, starts: np.ndarray, width: int):
    """A function returning the (n, width) blocks of ``data.<field>`` starting at ``starts``.

    When the blocks are contiguous (the usual case: free joints first, in order) it returns
    a view, which costs nothing per call; otherwise it gathers with fancy indexing.
    """
    array = getattr(data, field)
    n = len(starts)
    if n and np.array_equal(starts, starts[0] + width * np.arange(n)):
        view = array[starts[0] : starts[0] + width * n].reshape(n, width)
        return lambda: view
    index = (starts[:, None] + np.arange(width)).ravel()
    return lambda: array[index].reshape(n, width)


def settle(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    body_ids: list[int],
    params: PhysicsParams,
    min_time_s: float = 0.0,
) -> SettleOutcome:
    """Step until every body in ``body_ids`` (free-jointed) rests, diverges, leaves or times out.

    Args:
        min_time_s: no rest is declared before this simulated time; bodies released at
            rest would otherwise count as settled on the first step.
    """
    qpos_adr, qvel_adr = free_joint_addresses(model, body_ids)
    qpos_of = _block_reader(data, "qpos", qpos_adr, 7)
    qvel_of = _block_reader(data, "qvel", qvel_adr, 6)
    dt = model.opt.timestep
    record_every = max(1, round(1.0 / (params.trajectory_hz * dt)))
    # Records and checks fall on multiples of this many steps: MuJoCo runs the steps
    # between them in one call (the same states as one call per step, less Python).
    chunk = math.gcd(record_every, params.check_every_steps)
    max_steps = int(np.ceil(params.time_limit_s / dt))
    hold_checks = int(np.ceil(params.rest_hold_s / (params.check_every_steps * dt)))
    lin2, ang2 = params.rest_speed_m_s**2, params.rest_angular_speed_rad_s**2
    bound = params.world_half_extent_m
    warnings = data.warning.number  # a view: MuJoCo counts each kind of warning here as it steps
    times, poses = [0.0], [qpos_of().copy()]
    calm, status, step = 0, "timeout", 0
    while step < max_steps:
        steps = min(chunk, max_steps - step)
        mujoco.mj_step(model, data, steps)
        step += steps
        if step % record_every == 0:
            times.append(data.time)
            poses.append(qpos_of().copy())
        if step % params.check_every_steps:
            continue
        if any(warnings[w] for w in _INSTABILITY_WARNINGS):  # MuJoCo met a NaN/huge state and reset it
            status = "diverged"
            break
        # Plain floats: for a handful of bodies Python arithmetic costs less than numpy's calls.
        if any(abs(x) > bound or abs(y) > bound or z < -1.0 for x, y, z, *_ in qpos_of().tolist()):
            status = "left_world"
            break
        at_rest = all(vx * vx + vy * vy + vz * vz < lin2 and wx * wx + wy * wy + wz * wz < ang2
                      for vx, vy, vz, wx, wy, wz in qvel_of().tolist())
        calm = calm + 1 if (at_rest and data.time >= min_time_s) else 0
        if calm > hold_checks:
            status = "ok"
            break
    if times[-1] != data.time and status != "diverged":
        times.append(data.time)
        poses.append(qpos_of().copy())
    if sleep_enabled(model):
        wake_all(model, data)
        mujoco.mj_forward(model, data)  # the contacts of the resting bodies, which sleep skipped
    return SettleOutcome(status, float(data.time), step, np.asarray(times), np.asarray(poses))


_INSTABILITY_WARNINGS = tuple(int(w) for w in (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
))


# --- island sleeping -----------------------------------------------------------------
#
# MuJoCo freezes an island (bodies joined by contacts) once every body in it has stayed
# slower than ``opt.sleep_tolerance`` for ``mjMINAWAKE`` steps: its velocities are set to
# zero and it costs nothing (no integration, no collision with static geoms) until an
# awake body touches it, pushes it or moves it through ``qpos``. Settled clutter or a
# settled stack then waits for free while the released object falls. A sleeping body's
# contacts with the static world are not computed, so :func:`settle` wakes everything
# and recomputes them before it returns; and static bodies are placed once, so a model
# that moves them between episodes calls :func:`static_kinematics`.

SLEEP_TOLERANCE_DOC = ("MuJoCo island sleeping (m/s): bodies resting together below this speed for 10 steps are "
                       "frozen until an awake body touches them; 0 = off")


def set_sleep(model: mujoco.MjModel, tolerance_m_s: float) -> None:
    """Let islands sleep below ``tolerance_m_s`` (m/s; rotations count times the body's size); 0 turns it off."""
    if tolerance_m_s > 0:
        model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        model.opt.sleep_tolerance = tolerance_m_s
    else:
        model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)


def sleep_enabled(model: mujoco.MjModel) -> bool:
    """True when ``model`` lets islands sleep (:func:`set_sleep`)."""
    return bool(model.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP))


def static_kinematics(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Kinematics of every body, the static ones included, after their poses in the model changed.

    With sleeping enabled MuJoCo places static bodies once and then skips them; a model
    that moves them between episodes (a bin of another pose) must have them placed again.
    Without sleeping MuJoCo's own kinematics places them at every step: nothing to do.
    """
    if not sleep_enabled(model):
        return
    flags = model.opt.enableflags
    model.opt.enableflags = flags & ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    mujoco.mj_kinematics(model, data)
    model.opt.enableflags = flags


def wake_all(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Wake every sleeping island (MuJoCo's own wake rule, through a force applied for one kinematics pass)."""
    if not sleep_enabled(model) or (data.tree_asleep < 0).all():
        return
    saved = data.qfrc_applied.copy()
    data.qfrc_applied[:] = 1.0  # a tree under an applied force cannot sleep: mj_wake wakes its island
    mujoco.mj_kinematics(model, data)
    data.qfrc_applied[:] = saved


def body_contacts(model: mujoco.MjModel, data: mujoco.MjData) -> list[tuple[int, int]]:
    """(geom1, geom2) of every active contact with penetration or touching (dist <= 1 mm)."""
    pairs = []
    for i in range(data.ncon):
        contact = data.contact[i]
        if contact.dist <= 1e-3:
            pairs.append((int(contact.geom1), int(contact.geom2)))
    return pairs


FINAL_POSE_COLUMNS = ("final_x_m", "final_y_m", "final_z_m", "final_qw", "final_qx", "final_qy", "final_qz")


POSE_KEYS = ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")  # a free joint's position and wxyz quaternion
HIDDEN_POSITION_M = (0.0, 0.0, -50.0)  # under the ground plane: no camera ray reaches a body here


def rows_before_release(objects: list[dict], prefix: str, released_role: str) -> list[dict]:
    """The object rows posed as just before the release, for :func:`pose_at_rest`.

    Each row's ``final_*`` columns are replaced by its ``<prefix>_*`` columns (the pose
    when the released object let go, world frame), and the objects whose ``role`` is
    ``released_role`` are moved under the ground, out of sight, as they were not yet in the
    scene. Raises ``ValueError`` when a pose is missing (NaN): the episode never got there.
    """
    rows = []
    for row in objects:
        if row["role"] == released_role:
            pose = (*HIDDEN_POSITION_M, 1.0, 0.0, 0.0, 0.0)
        else:
            pose = tuple(row[f"{prefix}_{k}"] for k in POSE_KEYS)
            if not np.all(np.isfinite(pose)):
                raise ValueError(f"episode {row['episode']} object {row['object']}: no {prefix}_* pose")
        rows.append({**row, **dict(zip(FINAL_POSE_COLUMNS, pose))})
    return rows


def pose_at_rest(model: mujoco.MjModel, data: mujoco.MjData, objects: list[dict]) -> None:
    """Put body ``o<i>`` at object row ``i``'s final pose (world frame) and run ``mj_forward``.

    The last step of every task's ``final_scene``: the rows' ``final_*`` columns hold the
    free joint's position and wxyz quaternion at rest.
    """
    for i, row in enumerate(objects):
        a = model.jnt_qposadr[model.body_jntadr[model.body(f"o{i}").id]]
        data.qpos[a : a + 7] = [row[k] for k in FINAL_POSE_COLUMNS]
    mujoco.mj_forward(model, data)
