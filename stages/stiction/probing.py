"""Proprioceptive probing: refine the stiction GPIS with failed extractions (SPEC B; thesis sec. 5.4).

A failed extraction along direction ``u`` that exerted at most ``F`` (N) before aborting
shows that ``F u`` is inside the stiction set: the manifold lies beyond ``F`` along ``u``.
:func:`record_failure` therefore (1) drops the surface samples it contradicts, those
within ``cone_angle`` of ``u`` closer than the new bound, and (2) enters the thesis'
"datapoint at the maximum wrench magnitude that was exerted", as a surface sample at
``F (1 + margin)`` (the object did not move *at* ``F``, so the boundary is beyond it).
:func:`propose` refits the GPIS and proposes the next extraction vector, or reports the
object ``immovable`` once the whole surface (its closest point) lies beyond the limit.

The limit is the force norm (N) available along the extraction vector at the COM; a
grasp's torque limits are applied separately by :mod:`stages.stiction.grasp`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import ConfigError, InputError
from stages.stiction.directions import nearest_neighbour_angles
from stages.stiction.gpis import GPIS, ExtractionVector, ManifoldSamples

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ProbeState:
    """Surface samples for the GPIS plus what probing has learnt.

    Attributes:
        points: (n, D) surface samples in N (COM frame, world axes).
        capped: (n,) samples standing in for "never moves".
        force_limit: the largest force (N, > 0) the system can exert.
        failures: failed extractions recorded so far.
        length_scale, noise, offset: GPIS settings (see :meth:`GPIS.fit`).
    """

    points: FloatArray
    capped: NDArray[np.bool_]
    force_limit: float
    failures: int = 0
    length_scale: float = 0.5
    noise: float = 1e-2
    offset: float = 0.5

    def __post_init__(self) -> None:
        limit = float(self.force_limit)
        if not math.isfinite(limit) or limit <= 0.0:
            raise ConfigError(f"force_limit must be finite and > 0 N, got {self.force_limit!r}")
        pts = np.asarray(self.points, dtype=float)
        capped = np.asarray(self.capped, dtype=bool)
        if pts.ndim != 2 or capped.shape != (pts.shape[0],) or not np.all(np.isfinite(pts)):
            raise InputError(f"points (n, D) must be finite and match capped (n,): {pts.shape}, {capped.shape}")
        object.__setattr__(self, "force_limit", limit)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "capped", capped)

    @classmethod
    def from_samples(cls, samples: ManifoldSamples, force_limit: float, **gpis: float) -> "ProbeState":
        """Start probing from sampled manifold points (:func:`~stages.stiction.gpis.sample_manifold`)."""
        return cls(samples.points, samples.capped, force_limit, **gpis)


@dataclass(frozen=True)
class ProbeOutcome:
    """``status`` is ``"propose"`` (try ``extraction``) or ``"immovable"``; ``gpis`` is the fit used."""

    status: Literal["propose", "immovable"]
    extraction: ExtractionVector
    gpis: GPIS


def propose(state: ProbeState) -> ProbeOutcome:
    """Fit the GPIS to the current samples and propose the next extraction vector."""
    gpis = GPIS.fit(state.points, state.capped, length_scale=state.length_scale,
                    noise=state.noise, offset=state.offset)
    ev = gpis.extraction_vector()
    status: Literal["propose", "immovable"] = (
        "propose" if ev.bounded and ev.magnitude <= state.force_limit else "immovable")
    return ProbeOutcome(status, ev, gpis)


def _default_cone(points: FloatArray) -> float:
    rays = points / np.linalg.norm(points, axis=1, keepdims=True)
    unique = np.unique(np.round(rays, 9), axis=0)
    if len(unique) < 2:
        return 0.1
    return 1.5 * float(np.median(nearest_neighbour_angles(unique / np.linalg.norm(unique, axis=1, keepdims=True))))


def record_failure(state: ProbeState, direction: ArrayLike, max_exerted: float, *,
                   margin: float = 0.05, cone_angle: float | None = None) -> ProbeState:
    """Enter a failed extraction along ``direction`` that exerted up to ``max_exerted`` N.

    Args:
        state: the current samples.
        direction: extraction direction of the attempt (normalised here).
        max_exerted: largest force magnitude exerted before aborting (N, > 0).
        margin: relative distance beyond ``max_exerted`` at which the new surface sample sits.
        cone_angle: half-angle (rad) of the cone of contradicted samples; default 1.5 times
            the median angle between neighbouring sample rays.

    Returns:
        A new state (the input is not modified) with ``failures + 1``.
    """
    u = np.asarray(direction, dtype=float)
    if u.shape != (state.points.shape[1],) or not np.all(np.isfinite(u)) or np.linalg.norm(u) < 1e-12:
        raise InputError(f"direction must be a finite non-zero {state.points.shape[1]}-vector, got {direction!r}")
    f = float(max_exerted)
    if not math.isfinite(f) or f <= 0.0:
        raise InputError(f"max_exerted must be finite and > 0 N, got {max_exerted!r}")
    if not math.isfinite(margin) or margin < 0.0:
        raise ConfigError(f"margin must be finite and >= 0, got {margin!r}")
    u = u / np.linalg.norm(u)
    cone = _default_cone(state.points) if cone_angle is None else float(cone_angle)
    if not math.isfinite(cone) or cone < 0.0:
        raise ConfigError(f"cone_angle must be finite and >= 0 rad, got {cone_angle!r}")
    bound = f * (1.0 + margin)
    r = np.linalg.norm(state.points, axis=1)
    cos = (state.points @ u) / np.maximum(r, 1e-300)
    contradicted = (cos >= math.cos(cone)) & (r < bound)
    points = np.vstack([state.points[~contradicted], bound * u])
    capped = np.append(state.capped[~contradicted], False)
    return replace(state, points=points, capped=capped, failures=state.failures + 1)
