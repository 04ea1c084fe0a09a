"""The wrench at the sensor moved to the end-effector frame (thesis eqs. A.5-A.8).

``W_ee = Ad_{ee2ft}^T W_ft`` (A.8): ``g_ee2ft`` is the pose of the end-effector (tool)
frame in the sensor frame ``ft`` (4x4, m), and the transpose of its adjoint
``Ad_g = [[R, p^ R], [0, R]]`` (A.6) carries wrenches from ``ft`` to ``ee``: the force is
re-expressed in the end-effector axes and the torque taken about its origin.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from stages.stiction.wrench import transform_wrenches


def to_end_effector(g_ee_in_ft: ArrayLike, wrenches_ft: ArrayLike) -> NDArray:
    """``W_ee = Ad_{g_ee2ft}^T W_ft`` for one wrench (6,) or a stack (N, 6).

    Args:
        g_ee_in_ft: pose of the end-effector frame in the sensor frame (4x4, m).
        wrenches_ft: ``[f (N); tau (N m)]`` at the sensor origin, sensor axes.

    Returns:
        The same wrenches at the end-effector origin, end-effector axes (same shape).

    Raises:
        InputError: ``g_ee_in_ft`` not rigid or wrenches not finite (N, 6).
    """
    return transform_wrenches(g_ee_in_ft, np.asarray(wrenches_ft, dtype=float))
