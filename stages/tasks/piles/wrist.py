"""A simulated wrist force/torque sensor in the pull test, read as a robot would (SPEC B, D).

After the pull test (:mod:`stages.tasks.piles.pull`) has bracketed an object's extraction
force ``F`` with an ideal force at its centre of mass, :class:`WristPull` pulls it again
the way a robot would: through a gripper and a wrist sensor, reading the force with the
appendix A pipeline (:func:`measured_wrenches`, on :mod:`stages.stiction.wrist`).

The instruments (added to the pile's model, no geoms, so no contact changes):

* body ``ee`` (the end effector, mass ``ee_mass_kg``), welded to the object, its centre
  of mass ``ee_com_m`` from the sensor towards the object;
* body ``wrist`` (massless) welded to ``ee`` at the sensor frame ``ft``: origin at
  ``offset_m`` from the object's centre of mass along the pull direction ``u``, its z
  axis along ``u``; MuJoCo ``force`` and ``torque`` sensors on its site ``ft`` read the
  wrench between wrist and end effector.

The robot acts on the wrist: it holds the end effector's static wrench (its weight and
that weight's moment about ``ft``) and adds the pull ``F(t) u``, whose line passes through
the object's centre of mass, so the object feels what the ideal pull applies (plus the
end effector's inertia). The sensor's reading is the wrench the wrist exerts on the end
effector in frame ``ft`` plus a bias (per axis, uniform within ``+-force_bias_n`` /
``+-torque_bias_nm``, one draw per pull) and white noise, sampled at ``rate_hz``.

A measurement: a window of ``tare_s`` with no pull (the reference), then the pull ramps
linearly from 0 to ``ramp_factor * F`` over ``ramp_s``; the measured extraction force is
the pipeline's force along the pull at the first sample whose centre-of-mass
displacement exceeds the pull test's ``threshold_m``, the displacement counted from
where the object would be with no robot at all (:meth:`WristPull.drift`: a pile rebuilt
from its tables may creep over the seconds a measurement takes). An object that creeps by
itself past the threshold within that time is ``unstable`` and not measured (the pull
test's own rule, over the measurement's length instead of ``hold_s``). The physics step becomes
``1 / (rate_hz k)`` with the smallest whole ``k`` that is no longer than the pile's step,
and the sensor is read every ``k`` steps.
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
from stages.stiction.wrench import make_transform
from stages.stiction.wrist.frames import to_end_effector
from stages.stiction.wrist.mass import GRAVITY_M_S2, ee_static_wrench, subtract_ee_mass
from stages.stiction.wrist.smoothing import smooth
from stages.stiction.wrist.tare import tare, tare_reference

WristStatus = Literal["moved", "not_moved", "unstable", "skipped"]


class WristParams(Section):
    """``stiction.wrist``: the simulated wrist sensor and the robot's pull (SI units)."""

    rate_hz: float = Field(250.0, gt=0.0, le=2000.0, description="sensor sampling and control rate (Hz)")
    alpha: float = Field(0.01, gt=0.0, le=1.0, description="exponential smoothing factor at rate_hz")
    offset_m: float = Field(0.15, ge=0.0, le=2.0, description="sensor origin from the object's COM along the pull (m)")
    ee_mass_kg: float = Field(1.0, ge=0.0, le=100.0, description="end-effector mass distal to the sensor (kg)")
    ee_com_m: float = Field(0.05, ge=0.0, le=2.0, description="end-effector COM from the sensor towards the object (m)")
    force_noise_n: float = Field(0.2, ge=0.0, le=100.0, description="std of the white force noise per sample (N)")
    torque_noise_nm: float = Field(0.01, ge=0.0, le=10.0, description="std of the white torque noise per sample (N m)")
    force_bias_n: float = Field(2.0, ge=0.0, le=1000.0, description="force bias per axis within +-this (N)")
    torque_bias_nm: float = Field(0.1, ge=0.0, le=100.0, description="torque bias per axis within +-this (N m)")
    tare_s: float = Field(0.2, gt=0.0, le=10.0, description="no-pull window the tare averages (s)")
    ramp_s: float = Field(10.0, gt=0.0, le=100.0, description="time the pull takes from 0 to ramp_factor x F (s)")
    ramp_factor: float = Field(2.0, gt=1.0, le=100.0, description="top of the ramp, times the pull test's force")


@dataclass(frozen=True)
class WristResult:
    """One measurement (forces in N).

    Attributes:
        status: ``moved`` (crossed the threshold within the ramp), ``not_moved`` (the
            values are those at the ramp's end), ``unstable`` (with no robot at all the
            object moves more than the threshold within the measurement's length: zeros)
            or ``skipped`` (no measurement: zeros).
        force_n: the pipeline's force along the pull at the crossing.
        applied_n: the pull the robot applied at that sample.
        torque_nm: magnitude of the pipeline's torque about the end-effector origin there.
        samples: sensor samples taken (tare window included).
    """

    status: WristStatus
    force_n: float
    applied_n: float
    torque_nm: float
    samples: int


SKIPPED = WristResult("skipped", 0.0, 0.0, 0.0, 0)
UNSTABLE = WristResult("unstable", 0.0, 0.0, 0.0, 0)


def sensor_frame(com: np.ndarray, direction: np.ndarray, offset_m: float) -> np.ndarray:
    """Pose of the sensor frame ``ft`` in the world (4x4): origin ``com + offset u``, z along ``u``."""
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, u)
    x /= np.linalg.norm(x)
    return make_transform(np.column_stack([x, np.cross(u, x), u]), np.asarray(com) + offset_m * u)


def measured_wrenches(readings_ft: np.ndarray, tare_samples: int, params: WristParams, g_ft_world: np.ndarray) -> np.ndarray:
    """Appendix A on a trace of raw readings (N, 6), frame ``ft``: the wrenches (N, 6) at the end effector.

    Static end-effector mass subtraction (A.18), the tare against the mean of the first
    ``tare_samples`` (A.4a: with the end effector's weight already out, the tare removes
    the sensor's bias), exponential smoothing (A.4b) and the move to the end-effector
    frame (A.8): the object's centre of mass with the sensor's axes, ``offset_m`` along
    the sensor's -z.
    """
    rot = g_ft_world[:3, :3]
    # ECGA: origin at the end effector's COM, world axes; the sensor sits ee_com_m beyond it along u.
    g_ft_in_ecga = make_transform(rot, params.ee_com_m * rot[:, 2])
    net = subtract_ee_mass(readings_ft, params.ee_mass_kg, g_ft_in_ecga)
    tared = tare(net, tare_reference(net[:tare_samples]))
    filtered = smooth(tared, params.alpha)
    return to_end_effector(make_transform(np.eye(3), (0.0, 0.0, -params.offset_m)), filtered)


class WristPull:
    """Robot-style pulls on one pile; each builds its instrumented model afresh.

    Args:
        spec_xml: the pile's MJCF (the model ``final_scene`` compiles; bodies ``o<i>``).
        qpos: the pile's state at rest.
        params: the sensor's settings; ``threshold_m``: the pull test's moved threshold (m).
    """

    def __init__(self, spec_xml: str, qpos: np.ndarray, params: WristParams, threshold_m: float) -> None:
        self.xml, self.qpos, self.params, self.threshold_m = spec_xml, np.asarray(qpos, dtype=float), params, threshold_m
        self.steps = 0
        rest = mujoco.MjModel.from_xml_string(spec_xml)
        self._rest = (rest, mujoco.MjData(rest))
        self._rest[1].qpos[:] = self.qpos
        mujoco.mj_forward(*self._rest)
        self._k = max(1, math.ceil(1.0 / (params.rate_hz * rest.opt.timestep) - 1e-9))
        self._samples = max(1, round(params.tare_s * params.rate_hz)) + max(1, round(params.ramp_s * params.rate_hz))
        self._drift: np.ndarray | None = None

    def drift(self) -> np.ndarray:
        """Every body's COM (samples, nbody, 3; m) over a measurement's length with no robot at all.

        A pile rebuilt from its tables may creep over seconds (soft contacts, rolling
        shapes) though it rests over the pull test's ``hold_s``; a measurement counts the
        displacement from this trace, so an object's own creep does not read as moving.
        One run serves every object of the pile, so it runs once and is kept.
        """
        if self._drift is None:
            model = mujoco.MjModel.from_xml_string(self.xml)
            model.opt.timestep = 1.0 / (self.params.rate_hz * self._k)
            data = mujoco.MjData(model)
            data.qpos[:] = self.qpos
            mujoco.mj_forward(model, data)
            trace = np.empty((self._samples, model.nbody, 3))
            for s in range(self._samples):
                for _ in range(self._k):
                    mujoco.mj_step(model, data)
                trace[s] = data.xipos
            self.steps += self._samples * self._k
            self._drift = trace
        return self._drift

    def _instrumented(self, index: int, g_ft_world: np.ndarray) -> tuple[mujoco.MjModel, mujoco.MjData, int]:
        p = self.params
        spec = mujoco.MjSpec.from_string(self.xml)
        k = self._k
        spec.option.timestep = 1.0 / (p.rate_hz * k)
        rest, rest_data = self._rest
        body = rest.body(f"o{index}").id
        rot_b, pos_b = rest_data.xmat[body].reshape(3, 3), rest_data.xpos[body]
        local_pos = rot_b.T @ (g_ft_world[:3, 3] - pos_b)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, (rot_b.T @ g_ft_world[:3, :3]).ravel())
        ee = spec.body(f"o{index}").add_body(name="ee", pos=local_pos, quat=quat)
        ee.explicitinertial = True
        ee.mass = max(p.ee_mass_kg, 1e-9)
        ee.ipos = [0.0, 0.0, -p.ee_com_m]
        ee.inertia = [max(1e-3 * p.ee_mass_kg, 1e-9)] * 3  # a compact gripper: (1e-3 m^2) x its mass
        wrist = ee.add_body(name="wrist")
        wrist.add_site(name="ft")
        for kind in (mujoco.mjtSensor.mjSENS_FORCE, mujoco.mjtSensor.mjSENS_TORQUE):
            spec.add_sensor(type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="ft")
        model = spec.compile()
        data = mujoco.MjData(model)
        data.qpos[:] = self.qpos
        mujoco.mj_forward(model, data)
        return model, data, k

    def measure(self, index: int, direction: np.ndarray, force_n: float, rng: np.random.Generator) -> WristResult:
        """Pull object ``index`` along ``direction`` (world) through the wrist, ramping to ``ramp_factor * force_n``.

        Raises:
            InputError: a zero or non-finite direction, or ``force_n`` not finite and > 0.
        """
        u = np.asarray(direction, dtype=float)
        if u.shape != (3,) or not np.all(np.isfinite(u)) or np.linalg.norm(u) < 1e-12:
            raise InputError(f"pull direction must be a finite non-zero 3-vector, got {direction!r}")
        if not (math.isfinite(force_n) and force_n > 0.0):
            raise InputError(f"pull force must be finite and > 0 N, got {force_n!r}")
        p = self.params
        u = u / np.linalg.norm(u)
        rest, rest_data = self._rest
        g_ft = sensor_frame(rest_data.xipos[rest.body(f"o{index}").id], u, p.offset_m)
        model, data, k = self._instrumented(index, g_ft)
        body, wrist = model.body(f"o{index}").id, model.body("wrist").id
        rot = g_ft[:3, :3]
        # The robot holds the end effector's static wrench: its weight and that weight's moment about ft.
        hold_ft = ee_static_wrench(p.ee_mass_kg, make_transform(rot, p.ee_com_m * rot[:, 2]), GRAVITY_M_S2)
        hold_world = np.concatenate([rot @ hold_ft[:3], rot @ hold_ft[3:]])
        bias = np.concatenate([rng.uniform(-p.force_bias_n, p.force_bias_n, 3),
                               rng.uniform(-p.torque_bias_nm, p.torque_bias_nm, 3)])
        n_tare = max(1, round(p.tare_s * p.rate_hz))
        n_ramp = max(1, round(p.ramp_s * p.rate_hz))
        top = p.ramp_factor * force_n
        drift, threshold2 = self.drift()[:, rest.body(f"o{index}").id], self.threshold_m ** 2
        if float(np.max(np.linalg.norm(drift - rest_data.xipos[rest.body(f"o{index}").id], axis=1))) > self.threshold_m:
            return UNSTABLE
        readings, applied, crossed = [], [], None
        for s in range(n_tare + n_ramp):
            pull = top * max(0, s - n_tare + 1) / n_ramp
            data.xfrc_applied[wrist, :3] = hold_world[:3] + pull * u
            data.xfrc_applied[wrist, 3:] = hold_world[3:]
            for _ in range(k):
                mujoco.mj_step(model, data)
            self.steps += k
            # MuJoCo reads the force on the wrist from its parent; the robot's reading is its opposite.
            readings.append(-np.asarray(data.sensordata[:6]))
            applied.append(pull)
            delta = data.xipos[body] - drift[s]
            moved2 = float(delta @ delta)
            if not math.isfinite(moved2) or not np.all(np.isfinite(data.sensordata)):
                return SKIPPED
            if s >= n_tare and moved2 > threshold2:
                crossed = s
                break
        raw = np.asarray(readings)
        noise = np.concatenate([rng.normal(0.0, p.force_noise_n, (len(raw), 3)),
                                rng.normal(0.0, p.torque_noise_nm, (len(raw), 3))], axis=1)
        w_ee = measured_wrenches(raw + bias + noise, n_tare, p, g_ft)
        at = len(raw) - 1
        status: WristStatus = "moved" if crossed is not None else "not_moved"
        return WristResult(status, float(w_ee[at, 2]), float(applied[at]), float(np.linalg.norm(w_ee[at, 3:])),
                           len(raw))
