"""Stiction labels of one object: manifold, GPIS, extraction vector, grasp viability (SPEC B).

The per-object half of the ``stiction`` stage (:mod:`stages.piles.stiction`), also used
by the perception path (:mod:`stages.piles.perception`); its parameters are the
``stiction`` section of ``params.yaml`` (:class:`stages.piles.params.StictionParams`). Frames: the COM frame sits at the object's
centre of mass with world axes (z up); forces in N, torques in N m, lengths in m.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pipeline.errors import InputError
from stages.piles.params import StictionParams
from stages.stiction.directions import fibonacci_sphere
from stages.stiction.gpis import GPIS, ExtractionVector, sample_manifold
from stages.stiction.grasp import GraspLimits, grasp_in_com, manifold_wrenches, viable_extraction_set
from stages.stiction.manifold import StictionProblem, holds_at_rest, stiction_distance


def top_grasp(model, data, body: int, size: tuple[float, float, float]) -> np.ndarray:
    """The grasp pose (4x4, world frame, m) used for the viable set: a top grasp.

    Origin above the COM at the top of the object's bounding box (world z), the approach
    axis (grasp z) straight down, grasp x along the object's longest horizontal extent
    (``size``: the outer extents along the body axes, m): how a gripper or magnet would
    take an object from the top of a pile. Rigid by construction.
    """
    rot = data.xmat[body].reshape(3, 3)
    top = float(data.xpos[body][2] + np.abs(rot[2]) @ np.asarray(size) / 2.0)
    extent = np.linalg.norm(rot[:2], axis=0) * np.asarray(size)
    x = np.array([*rot[:2, int(np.argmax(extent))], 0.0])
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    z = np.array([0.0, 0.0, -1.0])
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = (data.xipos[body][0], data.xipos[body][1], top)
    return pose


def _finite(value: float, stand_in: float = 0.0) -> float:
    return float(value) if math.isfinite(value) else float(stand_in)


def label_problem(problem: StictionProblem, grasp_pose_world: np.ndarray, params: StictionParams,
                  rng: np.random.Generator, directions: np.ndarray | None = None) -> dict[str, Any]:
    """Prediction columns (:func:`schemas.stiction._label_columns`) and ``status`` for one object.

    Args:
        problem: the object and its contacts (COM frame = world axes at ``problem.com``).
        grasp_pose_world: 4x4 rigid grasp pose in the world frame (m).
        params: the ``stiction`` section.
        rng: the seeded generator the perturbations draw from.
        directions: (N, 3) unit directions; default ``fibonacci_sphere(params.directions)``.

    Returns:
        Column values, all finite; ``status`` is ``ok``, ``cannot_rest`` or ``unbounded``.

    Raises:
        InputError: the grasp pose is not a rigid transform.
        ConfigError: a grasp limit is not > 0.
    """
    g_g2com = grasp_in_com(grasp_pose_world, problem.com)
    limits = GraspLimits(params.grasp.max_force_n, params.grasp.max_torque_nm)
    dirs = fibonacci_sphere(params.directions) if directions is None else directions
    up = np.array([0.0, 0.0, 1.0])
    lift = stiction_distance(problem, up)
    out: dict[str, Any] = {"status": "ok", "lift_force_n": _finite(lift)}
    if not holds_at_rest(problem):
        samples = None
        distances = np.zeros(len(dirs))
        ev_dir, magnitude, std, var, nominal, bound, capped = up, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        out["status"] = "cannot_rest"
    else:
        samples = sample_manifold(problem, dirs, rng, sigma_mass=params.sigma_mass, sigma_mu=params.sigma_mu,
                                  sigma_angle=params.sigma_angle_rad, repeats=params.repeats)
        distances, capped = samples.distances, float(samples.capped.mean())
        try:
            gpis = GPIS.fit(samples.points, samples.capped, length_scale=params.gpis.length_scale,
                            noise=params.gpis.noise, offset=params.gpis.offset, optimize=params.gpis.optimize)
            ev = closest_point(gpis, len(dirs), params.gpis.refine)
            bounded = ev.bounded
        except InputError:  # too few finite samples: nothing breaks stiction
            ev, bounded = None, False
        if bounded:
            ev_dir, magnitude, var = ev.direction, ev.magnitude, ev.potential_variance
            # A flat potential has no delta-method std: fall back to the samples' spread.
            std = ev.magnitude_std if math.isfinite(ev.magnitude_std) else _ray_spread(samples, ev_dir)
            bound = magnitude + params.bound_sigmas * std
        else:
            ev_dir = ev.direction if ev is not None else up
            std = var = 0.0
            magnitude = bound = _never_moves(problem, samples)
            out["status"] = "unbounded"
        nominal = _finite(stiction_distance(problem, ev_dir), _never_moves(problem, samples))
    wrenches, finite = manifold_wrenches(samples.directions if samples is not None else dirs, distances)
    viable = viable_extraction_set(wrenches, g_g2com, limits, finite)
    at_grasp = viable_extraction_set(np.concatenate([magnitude * ev_dir, np.zeros(3)])[None, :], g_g2com, limits)
    out.update({
        "extraction_x": float(ev_dir[0]), "extraction_y": float(ev_dir[1]), "extraction_z": float(ev_dir[2]),
        "extraction_force_n": float(magnitude), "extraction_force_std_n": float(std),
        "potential_variance": float(var), "bound_n": float(bound), "nominal_force_n": float(nominal),
        "capped_share": float(capped), "extractable": bool(viable.extractable),
        "viable_share": float(viable.viable.mean()), "grasp_usage": _finite(float(at_grasp.usage[0]), 1e9),
    })
    return out


def _ring_rays(u: np.ndarray, radius: float) -> np.ndarray:
    """``u`` and 24 unit rays on three rings of up to ``radius`` rad about it (8 each)."""
    a = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    return np.array([u] + [math.cos(t) * u + math.sin(t) * (math.cos(p) * a + math.sin(p) * b)
                           for t in (radius / 3, 2 * radius / 3, radius) for p in np.arange(8) * math.pi / 4])


def closest_point(gpis: GPIS, n_directions: int, refine: str = "local") -> ExtractionVector:
    """The extraction vector: the GPIS zero level's point closest to the origin (SPEC B).

    First the closest crossing along the sample rays; then ``refine``: ``local`` searches
    rings of rays about the best one, out to one sample spacing (``sqrt(4 pi / n)`` rad),
    then again about the new best out to a third of it (some 4 degrees apart at n = 32):
    the resolution a pull direction needs, at a fifth of the cost of ``nelder-mead``, the
    GPIS's own refinement; ``none`` keeps the best sample ray.
    """
    if refine == "nelder-mead":
        return gpis.extraction_vector(refine=True)
    best = gpis.extraction_vector(refine=False)
    if refine == "none" or not best.bounded:
        return best
    radius = math.sqrt(4.0 * math.pi / n_directions)
    for _ in range(2):
        local = gpis.extraction_vector(_ring_rays(best.direction, radius), refine=False)
        if local.bounded and local.magnitude <= best.magnitude:
            best = local
        radius /= 3.0
    return best


def _never_moves(problem: StictionProblem, samples) -> float:
    """Finite stand-in (N) for an infinite bound: the sample cap (3 times the median finite
    sample, above every finite one) or, with no finite sample, 3 times everything that
    presses on the object (own weight plus every load)."""
    if np.isfinite(samples.distances).any() and (samples.distances > 0).any():
        return float(samples.cap)
    return 3.0 * (problem.weight + sum(c.magnitude for c in problem.contacts))


def _ray_spread(samples, direction: np.ndarray) -> float:
    """Std (N) of the finite samples within 30 degrees of ``direction``; 0 if fewer than 2."""
    near = (samples.directions @ direction > math.cos(math.radians(30.0))) & np.isfinite(samples.distances)
    return float(np.std(samples.distances[near])) if near.sum() >= 2 else 0.0
