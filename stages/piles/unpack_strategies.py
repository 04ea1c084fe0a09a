"""How the next object is chosen: the planner and the two baselines (SPEC B).

Every strategy unpacks one :class:`~stages.piles.unpack_scene.PileScene` with the same
capability (``stiction.grasp`` at the top grasp) and returns its tries as rows of
:data:`schemas.unpack.UNPACK_TRIES_V1`.

``planner``: after every change of the pile (at the start and after each extraction) the
wrench graph is read from the contacts at rest and every remaining object gets its
perturbed manifold samples and GPIS (as in the ``stiction`` stage) as a
:class:`~stages.stiction.probing.ProbeState`. *Grasp candidate selection*: the objects
with a viable extraction wrench at the top grasp, looked for on two rays of the GPIS:
the extraction vector (the closest surface point) and straight up (a top grasp takes an
upward pull with no torque, a sideways one with a lever arm, so the closest point is not
always within the limits when an upward pull is); a ray is viable when its surface
distance is within the grasp limits along it. The extraction vector is kept when it is
viable, the upward ray only when it is not (the smoothed GPIS is least accurate at the
manifold's tip, straight up, where lifting meets the object's weight head on). Then the *reachability criterion*: an object with nothing resting on
it (no load edge in the wrench graph: the gripper's approach from above is clear) comes
before one under another object; ties go to the least share of the capability used,
then the index. The chosen object is pulled along the kept ray at its bound (surface
distance plus ``stiction.bound_sigmas`` std), or at the capability limit along it when
the bound is beyond it. A failed try adds the probing data point at the force exerted
(:func:`~stages.stiction.probing.record_failure`), refits and proposes again; an object
whose surface lies beyond the capability, or which failed ``unpack.max_probes`` times,
is immovable until the pile changes; so is a proposal that would repeat a failed try
(within ``unpack.repeat_deg`` of its direction, with no more force: typically a second
pull at the capability limit, which the smoothed GPIS proposes when one failure does not
move its surface past the limit).

``top_first``: the highest remaining COM first, straight up, at the capability limit;
``random``: a uniformly random remaining object, straight up, at the capability limit.
An object that failed is passed over until the pile changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.errors import InputError
from stages.piles.object_labels import closest_point
from stages.piles.params import StictionParams
from stages.piles.unpack_params import UnpackParams
from stages.piles.unpack_scene import PileScene
from stages.stiction.directions import fibonacci_sphere
from stages.stiction.gpis import GPIS, sample_manifold
from stages.stiction.graph import WrenchGraph
from stages.stiction.manifold import holds_at_rest
from stages.stiction.probing import ProbeOutcome, ProbeState, propose, record_failure
from stages.tasks.piles.contacts import graph_inputs

UP = np.array([0.0, 0.0, 1.0])


@dataclass
class Unpacking:
    """What one strategy did on one pile: its try rows and how it ended."""

    rows: list[dict[str, Any]]
    status: str


def _row(scene: PileScene, strategy: str, index: int, direction: np.ndarray, force: float, predicted: float,
         capability: float, torque_per_n: float, probes: int) -> dict[str, Any]:
    result, work = scene.try_pull(index, direction, force)
    return {"strategy": strategy, "object": index,
            "direction_x": float(direction[0]), "direction_y": float(direction[1]), "direction_z": float(direction[2]),
            "force_n": float(force), "torque_nm": float(force * torque_per_n), "predicted_n": float(predicted),
            "capability_n": float(capability), "success": result.status == "moved", "pull_status": result.status,
            "probe_count": int(probes), "work_j": float(work)}


def _end(scene: PileScene, rows: list, unpack: UnpackParams) -> str:
    if scene.diverged:
        return "diverged"
    if not scene.remaining:
        return "cleared"
    return "max_tries" if len(rows) >= unpack.max_tries else "stuck"


def unpack_straight_up(scene: PileScene, strategy: str, stiction: StictionParams, unpack: UnpackParams,
                       rng: np.random.Generator) -> Unpacking:
    """The baselines: ``top_first`` (highest first) or ``random`` order, straight up at capability."""
    rows: list[dict[str, Any]] = []
    failed: set[int] = set()
    while len(rows) < unpack.max_tries and not scene.diverged:
        left = [i for i in scene.remaining if i not in failed]
        if not left:
            break
        if strategy == "top_first":
            index = max(left, key=lambda i: (scene.height(i), -i))
        else:
            index = int(left[int(rng.integers(len(left)))])
        capability, torque_per_n = scene.capability(index, UP, stiction.grasp)
        row = _row(scene, strategy, index, UP, capability, 0.0, capability, torque_per_n, 0)
        rows.append(row)
        if row["success"]:
            scene.take_out(index)
            failed.clear()
        else:
            failed.add(index)
    return Unpacking(rows, _end(scene, rows, unpack))


def _probe_states(scene: PileScene, stiction: StictionParams, rng: np.random.Generator,
                  dirs: np.ndarray) -> tuple[dict[int, ProbeState], dict[int, bool]]:
    """Probe states of the remaining objects that can rest and have a surface, and whether each is loaded."""
    n = len(scene.objects)
    bodies, contacts, _ = graph_inputs(scene.model, scene.data, n, stiction.side_tolerance, stiction.near_contact_m)
    graph = WrenchGraph(bodies, contacts, sharing=stiction.sharing)
    states, loaded = {}, {}
    for i in scene.remaining:
        problem = graph.problem(f"o{i}")
        loaded[i] = bool(graph.loads_on(f"o{i}"))
        if not holds_at_rest(problem):
            continue
        samples = sample_manifold(problem, dirs, rng, sigma_mass=stiction.sigma_mass, sigma_mu=stiction.sigma_mu,
                                  sigma_angle=stiction.sigma_angle_rad, repeats=stiction.repeats)
        if int((~samples.capped).sum()) < 4:  # too few finite samples for a surface: never moves
            continue
        states[i] = ProbeState.from_samples(samples, stiction.grasp.max_force_n, length_scale=stiction.gpis.length_scale,
                                            noise=stiction.gpis.noise, offset=stiction.gpis.offset)
    return states, loaded


@dataclass(frozen=True)
class Ray:
    """A pull direction with the GPIS surface distance along it (N) and that distance's std (N)."""

    direction: np.ndarray
    distance: float
    std: float


def _rays(out: ProbeOutcome) -> list[Ray]:
    """The extraction vector's ray and, when the surface crosses it below the cap, the upward one."""
    ev = out.extraction
    rays = [Ray(ev.direction, ev.magnitude, ev.magnitude_std if math.isfinite(ev.magnitude_std) else 0.0)]
    up = out.gpis.ray_root(UP)
    if math.isfinite(up) and up < 0.999 * out.gpis.cap and float(ev.direction @ UP) < 1.0 - 1e-9:
        point = up * UP
        slope = float(out.gpis.gradient(point)[0] @ UP)
        var = float(out.gpis.variance(point)[0])
        rays.append(Ray(UP, up, math.sqrt(var) / slope if slope > 1e-300 else 0.0))
    return rays


def _force(ray: Ray, capability: float, stiction: StictionParams) -> float:
    """The force of a try along ``ray``: its bound, or the capability limit when that is lower."""
    return min(ray.distance + stiction.bound_sigmas * ray.std, capability)


def _repeats(failed: list[tuple[np.ndarray, float]], direction: np.ndarray, force: float,
             unpack: UnpackParams) -> bool:
    """Whether a try would repeat a failed one: within ``unpack.repeat_deg`` of it, with no more force."""
    cos = math.cos(math.radians(unpack.repeat_deg))
    return any(float(u @ direction) >= cos and f >= force * (1.0 - 1e-9) for u, f in failed)


def _propose(state: ProbeState, stiction: StictionParams) -> ProbeOutcome | None:
    """:func:`~stages.stiction.probing.propose` with the ``stiction`` stage's closest-point search.

    The same refit and the same ``immovable`` rule, but the closest point is searched as the
    ``stiction`` stage labels do (:func:`stages.piles.object_labels.closest_point`,
    ``stiction.gpis.refine``): the default ``local`` rings cost a fifth of the Nelder-Mead
    refinement ``propose`` runs, which took 70 % of the planner's time. None: the surface
    crosses no searched ray (nothing breaks stiction).
    """
    try:
        if stiction.gpis.refine == "nelder-mead":
            return propose(state)
        gpis = GPIS.fit(state.points, state.capped, length_scale=state.length_scale,
                        noise=state.noise, offset=state.offset)
        ev = closest_point(gpis, stiction.directions, stiction.gpis.refine)
    except InputError:
        return None
    movable = ev.bounded and ev.magnitude <= state.force_limit
    return ProbeOutcome("propose" if movable else "immovable", ev, gpis)


def unpack_planner(scene: PileScene, stiction: StictionParams, unpack: UnpackParams,
                   rng: np.random.Generator) -> Unpacking:
    """Grasp candidate selection with proprioceptive probing (module docstring)."""
    rows: list[dict[str, Any]] = []
    dirs = fibonacci_sphere(stiction.directions)
    while scene.remaining and len(rows) < unpack.max_tries and not scene.diverged:
        states, loaded = _probe_states(scene, stiction, rng, dirs)
        outcomes = {i: _propose(s, stiction) for i, s in states.items()}
        rays = {i: _rays(out) for i, out in outcomes.items() if out is not None and out.status == "propose"}
        probes = dict.fromkeys(states, 0)
        failed: dict[int, list[tuple[np.ndarray, float]]] = {i: [] for i in states}
        extracted = False
        while len(rows) < unpack.max_tries and not scene.diverged:
            candidates = []
            for i, out in outcomes.items():
                if out is None or out.status != "propose" or probes[i] >= unpack.max_probes:
                    continue
                for ray in rays[i]:  # the extraction vector first; straight up only where it is not viable
                    capability, torque_per_n = scene.capability(i, ray.direction, stiction.grasp)
                    force = _force(ray, capability, stiction)
                    if ray.distance <= capability and not _repeats(failed[i], ray.direction, force, unpack):
                        candidates.append((loaded[i], ray.distance / capability, i, capability, torque_per_n, ray))
                        break
            if not candidates:
                break
            _, _, i, capability, torque_per_n, ray = min(candidates, key=lambda c: c[:3])
            force = _force(ray, capability, stiction)
            row = _row(scene, "planner", i, ray.direction, force, ray.distance, capability, torque_per_n, probes[i])
            rows.append(row)
            if row["success"]:
                scene.take_out(i)
                extracted = True
                break
            probes[i] += 1
            failed[i].append((ray.direction, force))
            if row["pull_status"] != "not_moved":  # unstable: the try taught nothing about the force
                outcomes[i] = None
                continue
            states[i] = record_failure(states[i], ray.direction, force, margin=unpack.probe_margin)
            outcomes[i] = _propose(states[i], stiction)
            if outcomes[i] is not None and outcomes[i].status == "propose":
                rays[i] = _rays(outcomes[i])
        if not extracted:
            break
    return Unpacking(rows, _end(scene, rows, unpack))
