"""Electrical power of a DC actuator from its winding current and speed (thesis A.1).

Kirchhoff's voltage law over the winding gives ``V_w = I_w R_w + w K_e`` (A.1a) and
``P = I_w V_w = I_w^2 R_w + K_e w I_w`` (A.1b, A.2b): Joule losses plus the mechanical
power. Conservation of energy makes the back-EMF constant ``K_e`` (V s/rad) equal to the
torque constant ``K_t`` (N m/A), A.2f, so a motor's data sheet value serves for both.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import InputError


def _constants(resistance_ohm: float, k_e: float) -> None:
    if not (np.isfinite(resistance_ohm) and resistance_ohm >= 0.0):
        raise InputError(f"winding resistance must be finite and >= 0 ohm, got {resistance_ohm!r}")
    if not (np.isfinite(k_e) and k_e > 0.0):
        raise InputError(f"back-EMF constant K_e must be finite and > 0 V s/rad, got {k_e!r}")


def winding_voltage(current_a: ArrayLike, omega_rad_s: ArrayLike, resistance_ohm: float, k_e: float) -> NDArray:
    """``V_w = I_w R_w + w K_e`` (V), eq. A.1a, elementwise over current (A) and speed (rad/s)."""
    _constants(resistance_ohm, k_e)
    return np.asarray(current_a, dtype=float) * resistance_ohm + np.asarray(omega_rad_s, dtype=float) * k_e


def actuator_power(current_a: ArrayLike, omega_rad_s: ArrayLike, resistance_ohm: float, k_e: float) -> NDArray:
    """Electrical input power ``P = I^2 R_w + K_e w I`` (W), eq. A.2b, elementwise.

    Args:
        current_a: winding current ``I_w`` (A).
        omega_rad_s: rotor speed ``w`` (rad/s), same shape or broadcastable.
        resistance_ohm: winding resistance ``R_w`` (ohm), >= 0.
        k_e: back-EMF constant (V s/rad), numerically the torque constant ``K_t`` (N m/A).

    Raises:
        InputError: a constant out of range or a non-finite current or speed.
    """
    current = np.asarray(current_a, dtype=float)
    omega = np.asarray(omega_rad_s, dtype=float)
    if not (np.all(np.isfinite(current)) and np.all(np.isfinite(omega))):
        raise InputError("current and speed must be finite")
    return current * winding_voltage(current, omega, resistance_ohm, k_e)


def energy_j(power_w: ArrayLike, dt_s: float) -> float:
    """Energy (J) of a power trace sampled every ``dt_s`` seconds (trapezoidal rule)."""
    p = np.asarray(power_w, dtype=float)
    if p.ndim != 1 or not np.all(np.isfinite(p)):
        raise InputError(f"power must be a finite 1-D trace, got shape {p.shape}")
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise InputError(f"dt_s must be finite and > 0 s, got {dt_s!r}")
    return float(np.sum(0.5 * (p[1:] + p[:-1])) * dt_s) if p.size > 1 else 0.0
