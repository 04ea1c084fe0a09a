"""Exponential smoothing of the wrench at the control rate (thesis eq. A.4b).

The thesis filters the tared wrench with smoothing factor ``alpha = 0.01`` in its 250 Hz
loop to damp the deflection response. Its eq. A.4b is printed as
``W_filt = (1 - alpha) W_inst + alpha W_tare``; with ``alpha`` read as the weight of the
newest sample (the reading that gives the damped response the text describes) it is the
recurrence

    y_k = (1 - alpha) y_{k-1} + alpha x_k,

whose step response after ``k`` samples is ``1 - (1 - alpha)^k`` and whose time constant
is ``-1 / (rate ln(1 - alpha))`` seconds (about ``1 / (alpha rate)``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import InputError

#: The thesis' values (appendix A.2).
THESIS_ALPHA = 0.01
THESIS_RATE_HZ = 250.0


def _alpha(alpha: float) -> float:
    if not (math.isfinite(alpha) and 0.0 < alpha <= 1.0):
        raise InputError(f"smoothing factor alpha must lie in (0, 1], got {alpha!r}")
    return float(alpha)


def smooth(samples: ArrayLike, alpha: float = THESIS_ALPHA, initial: ArrayLike | None = None) -> NDArray:
    """Filter a sequence sample by sample: ``y_k = (1 - alpha) y_{k-1} + alpha x_k``.

    Args:
        samples: (N,) or (N, D) readings in time order (e.g. tared wrenches, N and N m).
        alpha: weight of the newest sample, in (0, 1]; 1 passes the samples through.
        initial: ``y_{-1}``, shape of one sample; default zeros (a tared, unloaded sensor).

    Returns:
        The filtered sequence, same shape as ``samples``.

    Raises:
        InputError: ``alpha`` outside (0, 1], non-finite samples or a mis-shaped ``initial``.
    """
    a = _alpha(alpha)
    x = np.asarray(samples, dtype=float)
    if x.ndim not in (1, 2) or not np.all(np.isfinite(x)):
        raise InputError(f"samples must be a finite (N,) or (N, D) array, got shape {x.shape}")
    y = np.zeros(x.shape[1:]) if initial is None else np.asarray(initial, dtype=float)
    if y.shape != x.shape[1:] or not np.all(np.isfinite(y)):
        raise InputError(f"initial must be finite with shape {x.shape[1:]}, got {y.shape}")
    out = np.empty_like(x)
    for k in range(len(x)):
        y = (1.0 - a) * y + a * x[k]
        out[k] = y
    return out


def step_response(samples: int, alpha: float = THESIS_ALPHA) -> float:
    """Share of a unit step the filter has reached after ``samples`` samples: ``1 - (1 - alpha)^k``."""
    if samples < 0:
        raise InputError(f"samples must be >= 0, got {samples!r}")
    return 1.0 - (1.0 - _alpha(alpha)) ** samples


def time_constant_s(alpha: float = THESIS_ALPHA, rate_hz: float = THESIS_RATE_HZ) -> float:
    """Time (s) to reach ``1 - 1/e`` of a step: ``-1 / (rate ln(1 - alpha))``; 0 for alpha = 1."""
    a = _alpha(alpha)
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise InputError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
    return 0.0 if a == 1.0 else -1.0 / (rate_hz * math.log1p(-a))
