"""The shared settle loop and MuJoCo island sleeping (stages/tasks/physics.py), in real MuJoCo."""

from __future__ import annotations

import mujoco
import pytest

from stages.tasks.physics import PhysicsParams, set_sleep, settle, sleep_enabled, static_kinematics, wake_all

pytestmark = pytest.mark.sim

SCENE = """
<mujoco>
  <option timestep="0.005" integrator="implicitfast"/>
  <worldbody>
    <geom name="ground" type="plane" size="5 5 0.1"/>
    <body name="shelf" pos="0 0 0.3"><geom name="shelf" type="box" size="0.2 0.2 0.01"/></body>
    <body name="box" pos="0 0 0.4"><freejoint/><geom type="box" size="0.05 0.04 0.03" mass="0.3"/></body>
    <body name="far" pos="2 0 0.1"><freejoint/><geom type="box" size="0.05 0.05 0.05" mass="0.3"/></body>
  </worldbody>
</mujoco>
"""


def _scene(sleep_m_s: float = 0.0) -> tuple[mujoco.MjModel, mujoco.MjData, list[int]]:
    model = mujoco.MjModel.from_xml_string(SCENE)
    set_sleep(model, sleep_m_s)
    return model, mujoco.MjData(model), [model.body("box").id, model.body("far").id]


def test_settle_runs_the_same_states_as_one_step_at_a_time():
    model, data, bodies = _scene()
    data.qvel[0:3] = (0.3, -0.2, 0.0)  # slides and tumbles off the shelf
    out = settle(model, data, bodies, PhysicsParams(), min_time_s=0.05)
    assert out.status == "ok" and out.steps % 5 == 0 and out.steps > 40

    reference = mujoco.MjData(model)
    reference.qvel[0:3] = (0.3, -0.2, 0.0)
    for _ in range(out.steps):
        mujoco.mj_step(model, reference)
    assert reference.qpos.tobytes() == data.qpos.tobytes()
    assert reference.time == data.time == out.time_s


def test_set_sleep_switches_mujoco_island_sleeping():
    model, _, _ = _scene(0.005)
    assert sleep_enabled(model) and model.opt.sleep_tolerance == 0.005
    set_sleep(model, 0.0)
    assert not sleep_enabled(model)


def test_a_resting_body_falls_asleep_and_settle_returns_its_contacts():
    model, data, bodies = _scene(0.005)
    out = settle(model, data, bodies, PhysicsParams(), min_time_s=0.05)
    assert out.status == "ok"
    # settle woke everything and recomputed the contacts that sleeping bodies skip
    assert (data.tree_asleep < 0).all()
    touching = {(model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]) for c in data.contact[: data.ncon]}
    assert (model.body("shelf").id, bodies[0]) in touching and (0, bodies[1]) in touching

    for _ in range(3 * mujoco.mjMINAWAKE):
        mujoco.mj_step(model, data)
    assert (data.tree_asleep >= 0).all()  # both at rest: both asleep, velocities exactly zero
    assert not data.qvel.any()


def test_a_sleeping_body_moved_by_hand_wakes_and_falls():
    # The episodes place parked bodies through qpos: MuJoCo must notice and wake them.
    model, data, bodies = _scene(0.005)
    settle(model, data, bodies, PhysicsParams(), min_time_s=0.05)
    for _ in range(3 * mujoco.mjMINAWAKE):
        mujoco.mj_step(model, data)
    tree = model.body_treeid[bodies[1]]
    assert data.tree_asleep[tree] >= 0
    far = model.jnt_qposadr[model.body_jntadr[bodies[1]]]
    data.qpos[far + 2] = 1.0
    for _ in range(20):
        mujoco.mj_step(model, data)
    assert data.tree_asleep[tree] < 0 and data.qpos[far + 2] < 0.99


def test_wake_all_wakes_every_island_and_takes_its_force_off():
    model, data, bodies = _scene(0.005)
    settle(model, data, bodies, PhysicsParams(), min_time_s=0.05)
    for _ in range(3 * mujoco.mjMINAWAKE):
        mujoco.mj_step(model, data)
    assert data.ncon == 0  # asleep: no contacts computed
    wake_all(model, data)
    assert (data.tree_asleep < 0).all() and not data.qfrc_applied.any()
    mujoco.mj_forward(model, data)
    assert data.ncon >= 2


def test_static_kinematics_moves_a_static_body_that_sleeping_would_leave_behind():
    model, data, _ = _scene(0.005)
    mujoco.mj_forward(model, data)
    shelf = model.body("shelf").id
    model.body_pos[shelf] = (0.5, 0.0, 0.3)
    mujoco.mj_kinematics(model, data)
    assert data.xpos[shelf][0] == 0.0  # MuJoCo skips static bodies once placed when sleeping is on
    static_kinematics(model, data)
    assert data.xpos[shelf][0] == 0.5
    assert sleep_enabled(model)
