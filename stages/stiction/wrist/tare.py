"""Force/torque tare (thesis eq. A.4a): readings relative to one taken before contact.

``W_tare = W_inst - W_init``: the reference ``W_init`` (frame ``ft``, N and N m) is taken
when the controller engages, before the tool touches anything, so a constant sensor
offset (bias, drift since power-up) drops out of every later reading.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import InputError


def _wrenches(value: ArrayLike, name: str) -> NDArray:
    arr = np.asarray(value, dtype=float)
    if arr.shape[-1:] != (6,) or arr.ndim > 2:
        raise InputError(f"{name} must have shape (6,) or (N, 6), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


def tare_reference(readings_ft: ArrayLike) -> NDArray:
    """``W_init`` (6,): the mean of the readings (N, 6) of a window before contact.

    One reading would do (the thesis takes the one at engagement); the mean of a window
    averages the sensor's noise out of the reference.

    Raises:
        InputError: no reading, or readings not finite (N, 6).
    """
    arr = _wrenches(readings_ft, "tare readings")
    if arr.ndim != 2 or len(arr) == 0:
        raise InputError(f"the tare needs a window of readings (N, 6) with N >= 1, got shape {arr.shape}")
    return arr.mean(axis=0)


def tare(readings_ft: ArrayLike, reference_ft: ArrayLike) -> NDArray:
    """``W_tare = W_inst - W_init`` (eq. A.4a) for one reading (6,) or a stack (N, 6), frame ``ft``."""
    return _wrenches(readings_ft, "readings") - _wrenches(reference_ft, "tare reference").reshape(6)
