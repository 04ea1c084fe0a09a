"""Stiction manifold in a grasp frame and the viable extraction set (SPEC B; thesis eq. 5.1, 5.2).

``W_g^sb = Ad_{g_g2com}^T W_com^sb`` moves every manifold wrench from the COM frame (at the
centre of mass, axes aligned with the world, SPEC B) to the grasp frame; intersecting with
the grasp wrench limits ``W_g^c = {|f| <= max_force, |tau| <= max_torque}`` gives the
viable set ``W_g^v``. Along a manifold ray the stiction breaking set is ``{s W : s >= 1}``
and ``W_g^c`` is convex around the origin, so the ray holds viable wrenches exactly when
its manifold wrench ``W`` itself is within the limits; then ``{s W : 1 <= s <= s_max}``
is viable. An empty set (the thesis' ``{0}``) means the object is not extractable there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import ConfigError, InputError
from stages.stiction.wrench import transform_wrenches, validate_transform

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GraspLimits:
    """Grasp wrench limits: ``max_force`` (N) and ``max_torque`` (N m), both > 0."""

    max_force: float
    max_torque: float

    def __post_init__(self) -> None:
        for name in ("max_force", "max_torque"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0.0:
                raise ConfigError(f"{name} must be finite and > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)


def manifold_wrenches(directions: ArrayLike, distances: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Force-space manifold points as pure-force wrenches at the COM.

    Args:
        directions: (n, 3) unit directions, or (n, 2) planar (x, z) ones, which are embedded
            as (x, 0, z).
        distances: (n,) manifold distances in N; ``inf`` rows never break stiction.

    Returns:
        ``(wrenches, finite)``: (n, 6) ``[f; 0]`` in the COM frame (zero rows where the
        distance is infinite) and the mask of finite rows.
    """
    dirs = np.asarray(directions, dtype=float)
    dist = np.asarray(distances, dtype=float)
    if dirs.ndim != 2 or dirs.shape[1] not in (2, 3) or dist.shape != (dirs.shape[0],):
        raise InputError(f"directions (n, 2|3) and distances (n,) do not match: {dirs.shape}, {dist.shape}")
    if not np.all(np.isfinite(dirs)) or np.any(np.isnan(dist)) or np.any(dist < 0.0):
        raise InputError("directions must be finite and distances >= 0 (inf allowed)")
    if dirs.shape[1] == 2:
        dirs = np.column_stack([dirs[:, 0], np.zeros(len(dirs)), dirs[:, 1]])
    finite = np.isfinite(dist)
    forces = np.where(finite[:, None], dirs * np.where(finite, dist, 0.0)[:, None], 0.0)
    return np.hstack([forces, np.zeros_like(forces)]), finite


def grasp_in_com(grasp_pose_world: ArrayLike, com_world: ArrayLike) -> FloatArray:
    """``g_g2com``: the grasp pose (world frame, 4x4, m) seen from the world-aligned COM frame."""
    g = validate_transform(grasp_pose_world, "grasp_pose_world").copy()
    com = np.asarray(com_world, dtype=float)
    if com.shape != (3,) or not np.all(np.isfinite(com)):
        raise InputError(f"com_world must be a finite 3-vector, got {com_world!r}")
    g[:3, 3] -= com
    return g


@dataclass(frozen=True)
class ViableSet:
    """The viable extraction set at one grasp.

    Attributes:
        wrenches: (n, 6) manifold wrenches in the grasp frame ``[f (N); tau (N m)]``.
        viable: (n,) rays whose manifold wrench is within the limits.
        usage: (n,) ``max(|f| / max_force, |tau| / max_torque)`` (inf for infinite rows).
        max_scale: (n,) largest ``s`` keeping ``s W`` within limits (0 where not viable).
        extractable: True when any ray is viable.
        best: index of the viable wrench using the least capability, or None.
    """

    wrenches: FloatArray
    viable: NDArray[np.bool_]
    usage: FloatArray
    max_scale: FloatArray
    extractable: bool
    best: int | None


def viable_extraction_set(wrenches_com: ArrayLike, g_g2com: ArrayLike, limits: GraspLimits,
                          finite: ArrayLike | None = None) -> ViableSet:
    """``W_g^v = Ad_{g_g2com}^T W_com^sb  ∩  W_g^c`` (thesis eq. 5.1, 5.2).

    Args:
        wrenches_com: (n, 6) manifold wrenches at the COM (world-aligned axes).
        g_g2com: pose of the grasp frame in the COM frame (4x4 rigid, m).
        limits: the system's grasp wrench limits.
        finite: (n,) rows that are real manifold points (False: never breaks stiction).

    Raises:
        InputError: ``g_g2com`` is not rigid or the wrenches are malformed.
    """
    if not isinstance(limits, GraspLimits):
        raise ConfigError(f"limits must be a GraspLimits, got {limits!r}")
    w_com = np.asarray(wrenches_com, dtype=float)
    if w_com.ndim != 2 or w_com.shape[1] != 6:
        raise InputError(f"wrenches_com must have shape (n, 6), got {w_com.shape}")
    ok = np.ones(len(w_com), bool) if finite is None else np.asarray(finite, bool)
    if ok.shape != (len(w_com),):
        raise InputError(f"finite must have shape ({len(w_com)},), got {ok.shape}")
    w_g = transform_wrenches(validate_transform(g_g2com, "g_g2com"), np.where(ok[:, None], w_com, 0.0))
    usage = np.maximum(np.linalg.norm(w_g[:, :3], axis=1) / limits.max_force,
                       np.linalg.norm(w_g[:, 3:], axis=1) / limits.max_torque)
    usage = np.where(ok, usage, math.inf)
    viable = usage <= 1.0
    with np.errstate(divide="ignore"):
        scale = np.where(viable, 1.0 / np.where(usage > 0.0, usage, 1.0), 0.0)
    scale = np.where(viable & (usage == 0.0), math.inf, scale)
    best = int(np.argmin(np.where(viable, usage, math.inf))) if viable.any() else None
    return ViableSet(w_g, viable, usage, scale, bool(viable.any()), best)
