"""Static end-effector mass subtraction (thesis eqs. A.16-A.18).

A wrist sensor carries the end effector distal to it. For slow motions its weight is the
whole of its effect: a point mass ``m`` (kg) at the end effector's centre of mass, which
in the *ECGA* frame (origin at that centre, axes gravity aligned, z up) is the wrench
``W_ecga = [0, 0, m g, 0, 0, 0]`` the wrist must exert to hold it (A.16). At the sensor it
reads ``Ad_{g_ft2ecga}^T W_ecga``, where ``g_ft2ecga`` is the pose of the sensor frame in
the ECGA frame (A.17: ``[[I, d k], [0, 1]]`` for a centre of mass ``d`` below a
gravity-aligned sensor), and the net wrench is ``W_net = W_raw - Ad_{g_ft2ecga}^T W_ecga``
(A.18).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import InputError
from stages.stiction.wrench import transform_wrenches

#: Standard gravity (m/s^2).
GRAVITY_M_S2 = 9.81


def ee_static_wrench(mass_kg: float, g_ft_in_ecga: ArrayLike, gravity_m_s2: float = GRAVITY_M_S2) -> NDArray:
    """What the end effector's weight alone reads at the sensor (6,), frame ``ft``.

    Args:
        mass_kg: end-effector mass (kg), >= 0.
        g_ft_in_ecga: pose of the sensor frame in the ECGA frame (4x4, m).
        gravity_m_s2: magnitude of gravity (m/s^2), > 0.

    Raises:
        InputError: a negative or non-finite mass or gravity, or a non-rigid transform.
    """
    if not (math.isfinite(mass_kg) and mass_kg >= 0.0):
        raise InputError(f"end-effector mass must be finite and >= 0 kg, got {mass_kg!r}")
    if not (math.isfinite(gravity_m_s2) and gravity_m_s2 > 0.0):
        raise InputError(f"gravity must be finite and > 0 m/s^2, got {gravity_m_s2!r}")
    w_ecga = np.array([0.0, 0.0, mass_kg * gravity_m_s2, 0.0, 0.0, 0.0])
    return transform_wrenches(g_ft_in_ecga, w_ecga)


def subtract_ee_mass(readings_ft: ArrayLike, mass_kg: float, g_ft_in_ecga: ArrayLike,
                     gravity_m_s2: float = GRAVITY_M_S2) -> NDArray:
    """``W_net = W_raw - Ad_{g_ft2ecga}^T W_ecga`` (A.18) for one reading (6,) or a stack (N, 6)."""
    raw = np.asarray(readings_ft, dtype=float)
    if raw.shape[-1:] != (6,) or raw.ndim > 2 or not np.all(np.isfinite(raw)):
        raise InputError(f"readings must be finite (6,) or (N, 6), got shape {raw.shape}")
    return raw - ee_static_wrench(mass_kg, g_ft_in_ecga, gravity_m_s2)
