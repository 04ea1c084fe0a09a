"""Appendix A against worked numbers (stages.stiction.wrist)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import InputError
from stages.stiction.wrench import make_transform
from stages.stiction.wrist.frames import to_end_effector
from stages.stiction.wrist.mass import ee_static_wrench, subtract_ee_mass
from stages.stiction.wrist.power import actuator_power, energy_j, winding_voltage
from stages.stiction.wrist.smoothing import smooth, step_response, time_constant_s
from stages.stiction.wrist.tare import tare, tare_reference

K_T, R_W = 0.402, 3.9  # the thesis' RoboSimian actuator (A.3): N m/A (= V s/rad) and ohm


def test_power_with_the_thesis_motor_constants() -> None:
    # eq. A.3: P = 3.9 I^2 + 0.402 w I; at 2 A and 10 rad/s: 15.6 W of losses + 8.04 W of work.
    assert actuator_power(2.0, 10.0, R_W, K_T) == pytest.approx(23.64)
    assert winding_voltage(2.0, 10.0, R_W, K_T) == pytest.approx(11.82)
    assert actuator_power(2.0, 0.0, R_W, K_T) == pytest.approx(2.0**2 * R_W)  # stalled: Joule losses only
    currents, speeds = np.array([1.0, -1.5]), np.array([5.0, 20.0])
    assert np.allclose(actuator_power(currents, speeds, R_W, K_T), currents * winding_voltage(currents, speeds, R_W, K_T))
    assert energy_j([23.64] * 251, 0.004) == pytest.approx(23.64)  # one second at 250 Hz
    with pytest.raises(InputError, match="K_e"):
        actuator_power(1.0, 1.0, R_W, 0.0)
    with pytest.raises(InputError, match="resistance"):
        actuator_power(1.0, 1.0, -1.0, K_T)


def test_a_known_mass_at_a_known_offset() -> None:
    m, g = 2.0, 9.81
    # Centre of mass 0.1 m along the sensor's x, sensor axes gravity aligned: the sensor sits
    # at (-0.1, 0, 0) in ECGA and reads the weight plus its moment r x f = (0, -0.1 m g, 0).
    w = ee_static_wrench(m, make_transform(np.eye(3), (-0.1, 0.0, 0.0)))
    assert np.allclose(w, [0.0, 0.0, m * g, 0.0, -0.1 * m * g, 0.0])
    # A.17: the centre of mass d below the sensor along its z: a pure force.
    assert np.allclose(ee_static_wrench(m, make_transform(np.eye(3), (0.0, 0.0, 0.07))), [0, 0, m * g, 0, 0, 0])
    # The sensor upside down (x turned by pi): the same weight reads along its -z.
    flipped = make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.07))
    assert np.allclose(ee_static_wrench(m, flipped), [0, 0, -m * g, 0, 0, 0])
    contact = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    raw = np.stack([contact + w, 2 * contact + w])
    assert np.allclose(subtract_ee_mass(raw, m, make_transform(np.eye(3), (-0.1, 0.0, 0.0))), [contact, 2 * contact])
    with pytest.raises(InputError, match="mass"):
        ee_static_wrench(-1.0, np.eye(4))


def test_the_move_to_the_end_effector_frame() -> None:
    d, f = 0.15, 10.0
    g_ee_in_ft = make_transform(np.eye(3), (0.0, 0.0, -d))  # tool point d beyond the sensor along its -z
    assert np.allclose(to_end_effector(g_ee_in_ft, [0, 0, f, 0, 0, 0]), [0, 0, f, 0, 0, 0])  # along the axis
    # A lateral force at the sensor has the lever arm d about the tool point: (0, 0, d) x (f, 0, 0).
    assert np.allclose(to_end_effector(g_ee_in_ft, [f, 0, 0, 0, 0, 0]), [f, 0, 0, 0, d * f, 0])
    # The tool axes turned by pi/2 about z: the sensor's x is the tool's -y.
    turned = make_transform([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], (0.0, 0.0, 0.0))
    assert np.allclose(to_end_effector(turned, [f, 0, 0, 0, 0, 0]), [0, -f, 0, 0, 0, 0])


def test_a_tare_after_a_step() -> None:
    rng = np.random.default_rng(3)
    bias, step = np.array([4.0, -3.0, 1.0, 0.2, -0.1, 0.05]), np.array([0.0, 0.0, 25.0, 0.0, 0.5, 0.0])
    readings = np.tile(bias, (200, 1)) + rng.normal(0.0, 0.01, (200, 6))
    readings[100:] += step
    reference = tare_reference(readings[:50])  # a window before contact
    tared = tare(readings, reference)
    assert np.allclose(tared[:100].mean(axis=0), 0.0, atol=0.01)
    assert np.allclose(tared[100:].mean(axis=0), step, atol=0.01)
    with pytest.raises(InputError, match="window"):
        tare_reference(np.zeros((0, 6)))


def test_the_smoothing_step_response_at_250_hz() -> None:
    alpha, rate = 0.01, 250.0
    y, expected = 0.0, []
    for _ in range(250):  # the recurrence itself, one second of samples
        y = (1.0 - alpha) * y + alpha * 1.0
        expected.append(y)
    out = smooth(np.ones(250), alpha)
    assert np.allclose(out, expected)
    assert out[99] == pytest.approx(step_response(100, alpha)) and 0.63 < out[99] < 0.64  # 100 samples = 0.4 s
    tau = time_constant_s(alpha, rate)
    assert tau == pytest.approx(-1.0 / (rate * math.log(1.0 - alpha)))
    assert step_response(round(tau * rate), alpha) == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)
    wrenches = smooth(np.tile([0.0, 0.0, 10.0, 0.0, 0.0, 1.0], (100, 1)), alpha)
    assert np.allclose(wrenches[-1], [0, 0, 10 * out[99], 0, 0, out[99]])
    assert np.allclose(smooth(np.arange(5.0), 1.0), np.arange(5.0))
    with pytest.raises(InputError, match="alpha"):
        smooth(np.ones(3), 0.0)
