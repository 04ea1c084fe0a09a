"""The simulated wrist sensor (stages.tasks.piles.wrist): appendix A on a MuJoCo pull."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from pipeline.errors import InputError
from stages.stiction.manifold import GRAVITY
from stages.stiction.wrench import make_transform
from stages.stiction.wrist.mass import ee_static_wrench
from stages.tasks.physics import PhysicsParams
from stages.tasks.piles.task import scene_xml
from stages.tasks.piles.wrist import WristParams, WristPull, measured_wrenches, sensor_frame
from tests.tasks.test_piles_contacts import box

pytestmark = pytest.mark.sim
MU, MASS = 0.5, 4.0
COULOMB_N = MU * MASS * GRAVITY  # a horizontal pull
IDEAL = {"force_noise_n": 0.0, "torque_noise_nm": 0.0, "force_bias_n": 0.0, "torque_bias_nm": 0.0}


@pytest.fixture(scope="module")
def lone_box() -> tuple[str, np.ndarray]:
    """The MJCF and the rest state of a 4 kg box on the ground (mu 0.5)."""
    xml = scene_xml({"ground_mu": MU, "rolling_friction_m": 0.01}, [box((0.3, 0.2, 0.2), MASS, mu=MU)], PhysicsParams())
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[:3] = (0.0, 0.0, 0.1)
    for _ in range(100):
        mujoco.mj_step(model, data)
    return xml, data.qpos.copy()


def _measure(lone_box, params: WristParams, seed: int = 0, direction=(1.0, 0.0, 0.0)):
    return WristPull(*lone_box, params, 0.005).measure(0, np.array(direction), COULOMB_N, np.random.default_rng(seed))


def test_a_noiseless_unsmoothed_sensor_reads_the_applied_pull(lone_box) -> None:
    result = _measure(lone_box, WristParams(alpha=1.0, **IDEAL))
    assert result.status == "moved"
    assert result.applied_n == pytest.approx(COULOMB_N, rel=0.1)
    # What the robot applied minus what accelerates the end effector: within a per cent.
    assert result.force_n == pytest.approx(result.applied_n, rel=0.01)
    assert result.torque_nm < 0.005  # N m: the pull's line passes through the COM


def test_the_default_sensor_measures_coulombs_force(lone_box) -> None:
    result = _measure(lone_box, WristParams())
    assert result.status == "moved" and result.force_n == pytest.approx(COULOMB_N, rel=0.1)
    again = _measure(lone_box, WristParams())
    assert again == result  # same generator seed: the same bytes
    assert _measure(lone_box, WristParams(), seed=1).force_n != result.force_n  # other noise and bias


def test_a_pull_into_the_ground_is_not_moved(lone_box) -> None:
    result = _measure(lone_box, WristParams(ramp_s=1.0), direction=(0.1, 0.0, -1.0))
    assert result.status == "not_moved" and result.applied_n == pytest.approx(2.0 * COULOMB_N)


def test_the_pipeline_removes_weight_bias_and_lag() -> None:
    """Readings = the end effector's weight + a bias, then a pull step along the sensor's z."""
    params = WristParams(alpha=0.01, ee_mass_kg=2.0, ee_com_m=0.05, offset_m=0.15)
    u = np.array([0.0, 0.6, 0.8])
    g_ft = sensor_frame(np.zeros(3), u, params.offset_m)
    rot = g_ft[:3, :3]
    static = ee_static_wrench(params.ee_mass_kg, make_transform(rot, params.ee_com_m * rot[:, 2]))
    bias = np.array([1.5, -2.0, 0.5, 0.1, 0.05, -0.2])
    pull = np.zeros((600, 6))
    pull[100:, 2] = 30.0  # 30 N along u at the sensor origin, on the line through the COM
    out = measured_wrenches(pull + static + bias, 50, params, g_ft)
    assert np.allclose(out[:100], 0.0, atol=1e-9)
    expected = 30.0 * (1.0 - (1.0 - params.alpha) ** np.arange(1, 501))  # the recurrence's step response
    assert np.allclose(out[100:, 2], expected) and np.allclose(out[:, 3:], 0.0, atol=1e-9)


def test_bad_wrist_arguments(lone_box) -> None:
    wrist = WristPull(*lone_box, WristParams(), 0.005)
    with pytest.raises(InputError, match="direction"):
        wrist.measure(0, np.zeros(3), 10.0, np.random.default_rng(0))
    with pytest.raises(InputError, match="force"):
        wrist.measure(0, np.array([1.0, 0.0, 0.0]), math.inf, np.random.default_rng(0))
    for bad in ({"force_noise_n": -1.0}, {"alpha": 0.0}, {"rate_hz": 0.0}, {"ramp_factor": 1.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            WristParams(**bad)
