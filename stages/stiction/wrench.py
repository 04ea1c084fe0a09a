"""Rigid transforms, adjoints and wrench transforms (SPEC B; thesis eq. 5.1, appendix A).

Conventions (Murray, Li and Sastry, as the thesis):

* A twist is ``V = [v; w]`` (linear velocity in m/s first, angular velocity in rad/s last).
* A wrench is ``W = [f; tau]`` (force in N first, torque in N m last), so that the
  power ``V . W`` (W) is frame independent.
* ``g_ab = [[R, p], [0, 1]]`` is the pose of frame ``a`` expressed in frame ``b``: it maps
  coordinates of a point in ``a`` to its coordinates in ``b`` (``x_b = R x_a + p``), which
  is what the thesis calls a transform "a to b" (e.g. ``g_g2com``: grasp to COM).
* ``Ad_g = [[R, p^ R], [0, R]]`` maps twists expressed in ``a`` to ``b``; wrenches go the
  other way with the transpose, ``W_a = Ad_{g_ab}^T W_b`` (SPEC B).

All functions are pure; bad input raises :class:`pipeline.errors.InputError` naming the
argument and what is wrong.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import InputError

#: Tolerance on orthonormality, determinant and the last row of a rigid transform.
RIGID_TOL = 1e-6

FloatArray = NDArray[np.float64]


def _vector(value: ArrayLike, size: int, name: str) -> FloatArray:
    """Return ``value`` as a finite float vector of length ``size`` or raise InputError."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise InputError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def skew(p: ArrayLike) -> FloatArray:
    """Skew-symmetric matrix ``p^`` such that ``p^ @ x == np.cross(p, x)``.

    Args:
        p: 3-vector (any unit; the result has the same unit).

    Returns:
        The 3x3 matrix ``[[0, -p3, p2], [p3, 0, -p1], [-p2, p1, 0]]``.
    """
    x, y, z = _vector(p, 3, "p")
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def make_transform(rotation: ArrayLike, translation: ArrayLike) -> FloatArray:
    """Build ``g = [[R, p], [0, 1]]`` from a rotation matrix and a translation (m).

    Raises:
        InputError: if ``rotation`` is not a proper rotation or ``translation`` is not a
            finite 3-vector.
    """
    p = _vector(translation, 3, "translation")
    g = np.eye(4)
    g[:3, :3] = np.asarray(rotation, dtype=float)
    g[:3, 3] = p
    return validate_transform(g, "transform")


def validate_transform(g: ArrayLike, name: str = "g") -> FloatArray:
    """Check that ``g`` is a 4x4 rigid transform and return it as a float array.

    A rigid transform has an orthonormal rotation block with determinant +1 (a reflection
    is rejected), a finite translation and the last row ``[0, 0, 0, 1]``.

    Args:
        g: candidate 4x4 homogeneous transform (translation in m).
        name: how the caller calls it, used in the error message.

    Raises:
        InputError: naming ``name`` and the violated property.
    """
    arr = np.asarray(g, dtype=float)
    if arr.shape != (4, 4):
        raise InputError(f"{name} must be a 4x4 homogeneous transform, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} has non-finite entries")
    if not np.allclose(arr[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOL):
        raise InputError(f"{name} last row must be [0, 0, 0, 1], got {arr[3].tolist()}")
    rot = arr[:3, :3]
    err = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    if err > RIGID_TOL:
        raise InputError(f"{name} rotation block is not orthonormal (max |R^T R - I| = {err:.3g})")
    det = float(np.linalg.det(rot))
    if det < 0.0:
        raise InputError(f"{name} rotation block is a reflection (det = {det:.6g}, expected +1)")
    return arr


def invert_transform(g: ArrayLike) -> FloatArray:
    """Inverse rigid transform ``g^-1 = [[R^T, -R^T p], [0, 1]]`` (no matrix inversion)."""
    arr = validate_transform(g)
    rot, p = arr[:3, :3], arr[:3, 3]
    inv = np.eye(4)
    inv[:3, :3] = rot.T
    inv[:3, 3] = -rot.T @ p
    return inv


def adjoint(g: ArrayLike) -> FloatArray:
    """Adjoint ``Ad_g = [[R, p^ R], [0, R]]`` (6x6) acting on twists ``[v; w]``."""
    arr = validate_transform(g)
    rot, p = arr[:3, :3], arr[:3, 3]
    ad = np.zeros((6, 6))
    ad[:3, :3] = rot
    ad[:3, 3:] = skew(p) @ rot
    ad[3:, 3:] = rot
    return ad


def adjoint_inverse(g: ArrayLike) -> FloatArray:
    """``Ad_g^-1 = Ad_{g^-1} = [[R^T, -R^T p^], [0, R^T]]``, computed without inversion."""
    arr = validate_transform(g)
    rot, p = arr[:3, :3], arr[:3, 3]
    ad = np.zeros((6, 6))
    ad[:3, :3] = rot.T
    ad[:3, 3:] = -rot.T @ skew(p)
    ad[3:, 3:] = rot.T
    return ad


def wrench(force: ArrayLike, torque: ArrayLike = (0.0, 0.0, 0.0)) -> FloatArray:
    """Stack a force (N) and a torque (N m) into the wrench ``[f; tau]`` (6,)."""
    return np.concatenate([_vector(force, 3, "force"), _vector(torque, 3, "torque")])


def transform_wrenches(g_ab: ArrayLike, wrenches_b: ArrayLike) -> FloatArray:
    """Express wrenches given in frame ``b`` in frame ``a``: ``W_a = Ad_{g_ab}^T W_b``.

    Args:
        g_ab: pose of frame ``a`` in frame ``b`` (4x4, m).
        wrenches_b: one wrench (6,) or a stack (N, 6) ``[f (N); tau (N m)]`` in frame ``b``.

    Returns:
        The same shape, in frame ``a``. For ``R = I`` a pure force ``f`` at the origin of
        ``b`` becomes ``[f; (-p) x f]`` at ``a``: the torque of ``f`` about the origin of
        ``a``, which lies at ``p`` in ``b``.

    Raises:
        InputError: if ``g_ab`` is not rigid or the wrenches are not finite (N, 6).
    """
    ad_t = adjoint(g_ab).T
    arr = np.asarray(wrenches_b, dtype=float)
    if arr.shape[-1:] != (6,) or arr.ndim > 2:
        raise InputError(f"wrenches must have shape (6,) or (N, 6), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError("wrenches must be finite (cap infinite manifold points first)")
    return arr @ ad_t.T
