"""A pile being unpacked in MuJoCo: extraction tries, taking objects out, settling.

:class:`PileScene` holds one pile at rest (``final_scene``). :meth:`PileScene.try_pull` is one
trial of the pull test (:class:`stages.tasks.piles.pull.PullTest` with ``max_factor`` and
``min_factor`` 1: one force level held for ``hold_s`` from the rest state), its work the
force times the COM displacement along the direction over the trial (the trial ends once
past ``threshold_m``). :meth:`PileScene.take_out` parks an extracted object far from the pile,
weightless (``body_gravcomp`` 1), and lets the rest settle into a new rest state.

Capability (:meth:`PileScene.capability`): a force ``F u`` at the COM makes the wrench
``Ad^T [F u; 0]`` at the top grasp (:func:`stages.piles.object_labels.top_grasp`); the
largest ``F`` whose force and torque are both within ``stiction.grasp``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from stages.piles.object_labels import top_grasp
from stages.piles.params import GraspParams
from stages.stiction.grasp import grasp_in_com
from stages.stiction.wrench import transform_wrenches
from stages.tasks.piles.pull import PullParams, PullResult, PullTest

_PARK_M = 100.0  # parked objects float this far (m) from the pile along x, 2 m apart
_SETTLE_MIN_STEPS = 10  # settling runs at least this many steps before checking speeds


class PileScene:
    """One pile, its objects ``o0 .. o<n-1>`` (``objects``: their table rows, in index order)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, objects: list[dict], pull: PullParams,
                 settle_s: float, rest_speed_m_s: float) -> None:
        self.model, self.data, self.objects = model, data, objects
        self.bodies = [model.body(f"o{i}").id for i in range(len(objects))]
        self.remaining: list[int] = list(range(len(objects)))
        self.pull_params = pull.model_copy(update={"max_factor": 1.0, "min_factor": 1.0})
        self.settle_steps = max(1, math.ceil(settle_s / model.opt.timestep))
        self.rest_speed = rest_speed_m_s
        self.diverged = False
        self._at_rest()

    def _at_rest(self) -> None:
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.rest_qpos = self.data.qpos.copy()
        self.rest_xipos = self.data.xipos.copy()
        self.rest_xmat = self.data.xmat.copy()
        self._pull = PullTest(self.model, self.data, self.pull_params)

    def _restore(self) -> None:
        self.data.qpos[:] = self.rest_qpos
        self.data.qvel[:] = 0.0
        self.data.xfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def height(self, index: int) -> float:
        """COM height (m) of object ``index`` at rest."""
        return float(self.rest_xipos[self.bodies[index]][2])

    def grasp_wrench(self, index: int, direction: np.ndarray) -> tuple[float, float]:
        """``(|f|, |tau|)`` at the top grasp of a unit force along ``direction`` at the COM."""
        body = self.bodies[index]
        obj = self.objects[index]
        pose = top_grasp(self.model, self.data, body, (obj["size_x_m"], obj["size_y_m"], obj["size_z_m"]))
        g = grasp_in_com(pose, self.data.xipos[body])
        w = transform_wrenches(g, np.concatenate([direction, np.zeros(3)])[None, :])[0]
        return float(np.linalg.norm(w[:3])), float(np.linalg.norm(w[3:]))

    def capability(self, index: int, direction: np.ndarray, grasp: GraspParams) -> tuple[float, float]:
        """``(largest force N, torque per N of force m)`` along ``direction`` within ``grasp``."""
        f, tau = self.grasp_wrench(index, direction)
        usage = max(f / grasp.max_force_n, tau / grasp.max_torque_nm)
        return 1.0 / usage, tau / max(f, 1e-300)

    def try_pull(self, index: int, direction: np.ndarray, force_n: float) -> tuple[PullResult, float]:
        """One trial of ``force_n`` N along ``direction`` on object ``index``: the result and its work (J)."""
        body = self.bodies[index]
        result = self._pull.run(index, direction, force_n)
        work = 0.0
        if result.status in ("moved", "not_moved"):
            moved = float((self.data.xipos[body] - self.rest_xipos[body]) @ direction)
            work = force_n * max(moved, 0.0) if math.isfinite(moved) else 0.0
        if result.status == "diverged":
            self.diverged = True
        self._restore()
        return result, work

    def take_out(self, index: int) -> None:
        """Park object ``index`` away from the pile, weightless, and settle the rest."""
        m, d = self.model, self.data
        body = self.bodies[index]
        joint = m.body_jntadr[body]
        qa, va = m.jnt_qposadr[joint], m.jnt_dofadr[joint]
        d.qpos[qa : qa + 7] = (_PARK_M + 2.0 * index, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0)
        d.qvel[va : va + 6] = 0.0
        m.body_gravcomp[body] = 1.0
        self.remaining.remove(index)
        mujoco.mj_forward(m, d)
        for step in range(self.settle_steps):
            mujoco.mj_step(m, d)
            if not np.all(np.isfinite(d.qpos)):
                self.diverged = True
                return
            if step >= _SETTLE_MIN_STEPS and float(np.abs(d.qvel).max(initial=0.0)) < self.rest_speed:
                break
        self._at_rest()
