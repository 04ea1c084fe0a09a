"""Ground truth for the stiction labels: a quasi-static pull test in MuJoCo (SPEC B).

A force ``F u`` (N, world frame) is applied at the target's centre of mass
(``xfrc_applied``) in the pile at rest. A *trial* holds a constant force for ``hold_s``
from the rest state and asks whether the COM moves more than ``threshold_m``. The force
is ramped in steps, each a fresh trial: from the predicted bound it halves until the
object holds and doubles until it moves (up to ``max_factor`` times the bound), then
bisects the bracket down to ``tolerance`` of its upper end. The true extraction force
is that upper end: the smallest force seen to move the object.

Why steps and not one continuous ramp: past breakaway the object needs time to cover
the threshold, and a ramp keeps rising meanwhile, so its reading overstates the force
by ``(6 m threshold rate^2)^(1/3)`` (several per cent at any affordable rate). A held
level above breakaway by ``dF`` covers the threshold in ``sqrt(2 m threshold / dF)``,
so a trial of ``hold_s`` resolves ``dF = 2 m threshold / hold_s^2`` (0.04 N/kg at the
defaults, under 1 % of a typical breakaway force).

Before the ramp, a trial with no force (one per pile, shared by its objects) checks that
the object rests at all (MuJoCo contacts are soft; a pile rebuilt from its table may
creep): if it moves by itself the result is ``unstable`` with force 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np
from pydantic import Field

from pipeline.errors import InputError
from pipeline.params import Section

PullStatus = Literal["moved", "not_moved", "unstable", "diverged"]


class PullParams(Section):
    """``stiction.pull``: the pull test (SI units)."""

    hold_s: float = Field(0.5, gt=0.0, le=10.0, description="how long each force level is held (s)")
    threshold_m: float = Field(0.005, gt=0.0, le=0.5, description="COM displacement that counts as moved (m)")
    tolerance: float = Field(0.01, gt=0.0, le=0.5, description="relative width of the final force bracket")
    max_factor: float = Field(4.0, ge=1.0, le=1000.0, description="largest force tried, times the start force")
    min_factor: float = Field(1.0 / 64.0, gt=0.0, le=1.0, description="smallest force tried, times the start force")


@dataclass(frozen=True)
class PullResult:
    """Outcome of :meth:`PullTest.run` (forces in N, displacement in m).

    Attributes:
        status: ``moved`` (bracketed), ``not_moved`` (held at ``max_factor`` times the
            start; ``force_n`` is then that largest force, a lower bound of the truth),
            ``unstable`` (moved with no force; ``force_n`` 0) or ``diverged``.
        force_n: smallest force seen to move the object (see status).
        held_n: largest force seen not to move it (0 if none).
        trials: force levels tried (the shared no-force trial not counted); ``steps``:
            physics steps taken by this call.
        baseline_m: COM displacement over ``hold_s`` with no force.
    """

    status: PullStatus
    force_n: float
    held_n: float
    trials: int
    steps: int
    baseline_m: float


class PullTest:
    """Pull tests on one pile at rest; every trial restarts from the state given here.

    Args:
        model, data: the pile (bodies ``o<i>``) with ``data`` at rest (``mj_forward`` run).
        params: the test's settings.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, params: PullParams) -> None:
        self.model, self.data, self.params = model, data, params
        self.qpos0 = data.qpos.copy()
        self.hold_steps = max(1, int(math.ceil(params.hold_s / model.opt.timestep)))
        self.steps = 0
        self._baseline: np.ndarray | None = None

    def _reset(self) -> None:
        m, d = self.model, self.data
        d.qpos[:] = self.qpos0
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.xfrc_applied[:] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)

    def baseline(self, body: int) -> float:
        """Largest COM displacement (m) of ``body`` over ``hold_s`` with no force; inf if the pile diverges.

        One trial serves every body of the pile, so it runs once and is kept.
        """
        if self._baseline is None:
            self._reset()
            start, worst = self.data.xipos.copy(), np.zeros(self.model.nbody)
            for _ in range(self.hold_steps):
                mujoco.mj_step(self.model, self.data)
                self.steps += 1
                worst = np.maximum(worst, np.linalg.norm(self.data.xipos - start, axis=1))
            self._baseline = np.where(np.isfinite(worst), worst, np.inf)
        return float(self._baseline[body])

    def _trial(self, body: int, force: np.ndarray) -> float | None:
        """Largest COM displacement (m) within the hold, stopping once past the threshold; None if diverged."""
        m, d = self.model, self.data
        self._reset()
        start = d.xipos[body].copy()
        d.xfrc_applied[body, :3] = force
        threshold2, worst = self.params.threshold_m ** 2, 0.0
        for _ in range(self.hold_steps):
            mujoco.mj_step(m, d)
            self.steps += 1
            delta = d.xipos[body] - start
            moved2 = float(delta @ delta)
            if not math.isfinite(moved2):
                return None
            worst = max(worst, moved2)
            if moved2 > threshold2:
                break
        d.xfrc_applied[body, :3] = 0.0
        return math.sqrt(worst)

    def run(self, index: int, direction: np.ndarray, start_n: float) -> PullResult:
        """Pull object ``index`` along ``direction`` (world frame), starting the ramp at ``start_n`` N.

        Raises:
            InputError: a non-finite or zero direction, or ``start_n`` not finite and > 0.
        """
        u = np.asarray(direction, dtype=float)
        norm = float(np.linalg.norm(u)) if u.shape == (3,) and np.all(np.isfinite(u)) else 0.0
        if norm < 1e-12:
            raise InputError(f"pull direction must be a finite non-zero 3-vector, got {direction!r}")
        if not math.isfinite(start_n) or start_n <= 0.0:
            raise InputError(f"pull start force must be finite and > 0 N, got {start_n!r}")
        u, p = u / norm, self.params
        body = self.model.body(f"o{index}").id
        self.steps, trials = 0, 0
        baseline = self.baseline(body)
        if not math.isfinite(baseline):
            return PullResult("diverged", 0.0, 0.0, trials, self.steps, 0.0)
        if baseline > p.threshold_m:
            return PullResult("unstable", 0.0, 0.0, trials, self.steps, baseline)

        def moves(f: float) -> bool:
            nonlocal trials
            trials += 1
            out = self._trial(body, f * u)
            return out is None or out > p.threshold_m  # a blow-up under load counts as moving

        held, moved = 0.0, None
        f = start_n
        if moves(f):
            moved = f
            while f > p.min_factor * start_n:
                f /= 2.0
                if not moves(f):
                    held = f
                    break
                moved = f
        else:
            held = f
            while f < p.max_factor * start_n:
                f = min(2.0 * f, p.max_factor * start_n)
                if moves(f):
                    moved = f
                    break
                held = f
        if moved is None:
            return PullResult("not_moved", held, held, trials, self.steps, baseline)
        if held == 0.0:  # still moving at min_factor * start: it yields to (almost) any force
            return PullResult("moved", moved, 0.0, trials, self.steps, baseline)
        while moved - held > p.tolerance * moved:
            mid = 0.5 * (moved + held)
            if moves(mid):
                moved = mid
            else:
                held = mid
        return PullResult("moved", moved, held, trials, self.steps, baseline)
