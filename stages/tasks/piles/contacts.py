"""The MuJoCo side of a pile's stiction: contacts at rest as wrench-graph inputs (SPEC B).

:func:`pair_contacts` gathers MuJoCo's contact points per touching pair (object-object
and object-ground) into one edge of the directed wrench graph of
:mod:`stages.stiction.graph`: from the object that rests to its support.

- Point: the centroid of the pair's contact points weighted by their normal forces at
  rest (equal weights when none carries load), world frame, m.
- Normal: the same weighted mean of the unit normals, pointing into the resting object
  (where opposite normals cancel, the normal of the most loaded point).
- Direction of the edge: the object the mean normal points up into rests on the other.
  A *side* contact (normal within ``side_tolerance`` of horizontal) says nothing about
  who rests on whom; the object with the higher COM is taken as resting and the normal's
  downward part, if any, is dropped (a support pushes up or sideways).
- Friction: MuJoCo's mixed coefficient of the pair (the larger of the two geoms').
- Near pairs: objects that do not touch at rest but come within ``near_m`` are edges too
  (zero force, equal weights): the pull test moves an object by millimetres before it
  counts as moved, and a neighbour that close is met on the way.

Supports form no cycle in a real pile, but near-horizontal contacts can close one; then
the most horizontal edge of the cycle is dropped (counted in ``dropped``) — the graph is
a hierarchy in height (SPEC B). The pull test that measures the true extraction force
lives in :mod:`stages.tasks.piles.pull`.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import mujoco
import numpy as np

from schemas.piles import GROUND_INDEX
from stages.stiction.graph import GROUND, Body, Contact

#: Contacts with a signed distance above this (m) are not touching (as :func:`stages.tasks.physics.body_contacts`).
TOUCH_M = 1e-3


@dataclass(frozen=True)
class PairContact:
    """One aggregated edge ``upper -> lower`` (object indices, :data:`GROUND_INDEX` = ground).

    ``point`` (m) and ``normal`` (unit, into ``upper``) in the world frame; ``force_n`` is
    the summed normal force MuJoCo holds at rest (N); ``points`` the contact points merged.
    """

    upper: int
    lower: int
    point: np.ndarray
    normal: np.ndarray
    mu: float
    force_n: float
    points: int


def object_of_geom(model: mujoco.MjModel, n: int) -> np.ndarray:
    """Object index of every geom (bodies ``o<i>``); -1 for the ground and anything else."""
    index = {model.body(f"o{i}").id: i for i in range(n)}
    return np.array([index.get(int(b), GROUND_INDEX) for b in model.geom_bodyid])


def _raw_pairs(model: mujoco.MjModel, data: mujoco.MjData, n: int, near_m: float) -> dict[tuple[int, int], list]:
    """Contact points per object pair: (position, unit normal into the pair's second, force N, mu).

    Touching contacts come from ``data`` as it is; pairs that do not touch but come
    within ``near_m`` are found by a second collision pass with every geom margin set to
    ``near_m`` (then restored, so the physics is untouched) and enter with zero force.
    """
    owner = object_of_geom(model, n)
    force = np.zeros(6)
    pairs: dict[tuple[int, int], list] = defaultdict(list)

    def gather(limit: float, with_force: bool, skip: set) -> None:
        for k in range(data.ncon):
            c = data.contact[k]
            a, b = int(owner[c.geom1]), int(owner[c.geom2])
            key = (min(a, b), max(a, b))
            if c.dist > limit or a == b or key in skip:
                continue
            f = 0.0
            if with_force:
                mujoco.mj_contactForce(model, data, k, force)
                f = max(float(force[0]), 0.0)
            normal = np.array(c.frame[:3])  # from geom1 to geom2: the push on geom2's body
            into_second = normal if b == key[1] else -normal
            pairs[key].append((np.array(c.pos), into_second, f, float(c.friction[0])))

    gather(TOUCH_M, True, set())
    if near_m > TOUCH_M:
        margin = model.geom_margin.copy()
        try:
            model.geom_margin[:] = near_m
            mujoco.mj_collision(model, data)
            gather(near_m, False, set(pairs))
        finally:
            model.geom_margin[:] = margin
            mujoco.mj_forward(model, data)  # the physical contacts and forces again
    return pairs


def pair_contacts(model: mujoco.MjModel, data: mujoco.MjData, n: int, side_tolerance: float = 0.05,
                  near_m: float = 0.0) -> tuple[list[PairContact], int]:
    """Edges of the wrench graph from the contacts in ``data`` (call ``mj_forward`` first).

    Args:
        n: number of objects (bodies ``o0`` .. ``o<n-1>``).
        side_tolerance: |vertical component| of the mean normal below which a contact
            counts as a side contact (module docstring).
        near_m: pairs within this gap (m) that do not touch become edges too: a pull
            moves the object by millimetres before it counts as moved, and a neighbour
            that close is met on the way (module docstring).

    Returns:
        The edges, sorted by (upper, lower), and how many were dropped to break cycles.
    """
    com_z = np.array([data.xipos[model.body(f"o{i}").id][2] for i in range(n)])
    edges = []
    for (a, b), points in sorted(_raw_pairs(model, data, n, near_m).items()):
        pos = np.array([p[0] for p in points])
        normals = np.array([p[1] for p in points])
        f = np.array([p[2] for p in points])
        w = f / f.sum() if f.sum() > 0 else np.full(len(f), 1.0 / len(f))
        point, normal = w @ pos, w @ normals
        if np.linalg.norm(normal) < 0.1:  # opposite faces (an object wedged in a crate): the strongest point's
            normal = normals[int(np.argmax(w))]
        normal = normal / np.linalg.norm(normal)
        if a == GROUND_INDEX or abs(normal[2]) > side_tolerance:
            upper_is_b = a == GROUND_INDEX or normal[2] > 0.0
        else:  # a side contact: the higher COM rests on the lower
            upper_is_b = bool(com_z[b] >= com_z[a])
        upper, lower = (b, a) if upper_is_b else (a, b)
        into = normal if upper_is_b else -normal
        if into[2] < 0.0:  # a near-horizontal side contact: keep its horizontal push only
            into = np.array([into[0], into[1], 0.0])
            into /= max(np.linalg.norm(into), 1e-12)
        edges.append(PairContact(upper, lower, point, into, float(np.mean([p[3] for p in points])),
                                 float(f.sum()), len(points)))
    return _break_cycles(edges)


def _break_cycles(edges: list[PairContact]) -> tuple[list[PairContact], int]:
    dropped = 0
    while True:
        cycle = _find_cycle(edges)
        if cycle is None:
            return edges, dropped
        weakest = min(cycle, key=lambda e: (abs(e.normal[2]), e.upper, e.lower))
        edges = [e for e in edges if e is not weakest]
        dropped += 1


def _find_cycle(edges: list[PairContact]) -> list[PairContact] | None:
    out: dict[int, list[PairContact]] = defaultdict(list)
    for e in edges:
        if e.lower != GROUND_INDEX:
            out[e.upper].append(e)
    state: dict[int, int] = {}
    stack: list[PairContact] = []

    def visit(node: int) -> list[PairContact] | None:
        state[node] = 1
        for e in out[node]:
            stack.append(e)
            if state.get(e.lower) == 1:
                start = next(i for i, s in enumerate(stack) if s.upper == e.lower)
                return stack[start:]
            if e.lower not in state and (found := visit(e.lower)) is not None:
                return found
            stack.pop()
        state[node] = 2
        return None

    for node in sorted(out):
        if node not in state and (found := visit(node)) is not None:
            return found
    return None


def object_name(index: int) -> str:
    """Wrench-graph node name of an object index (the ground is :data:`GROUND`)."""
    return GROUND if index == GROUND_INDEX else f"o{index}"


def graph_inputs(model: mujoco.MjModel, data: mujoco.MjData, n: int, side_tolerance: float = 0.05,
                 near_m: float = 0.0) -> tuple[list[Body], list[Contact], int]:
    """Bodies (true mass, COM at rest) and contacts for :class:`stages.stiction.graph.WrenchGraph`.

    Returns:
        ``(bodies, contacts, dropped)``; ``dropped`` counts edges removed to break cycles.
    """
    edges, dropped = pair_contacts(model, data, n, side_tolerance, near_m)
    bodies = [Body(f"o{i}", float(model.body_mass[model.body(f"o{i}").id]), data.xipos[model.body(f"o{i}").id].copy())
              for i in range(n)]
    contacts = [Contact(object_name(e.upper), object_name(e.lower), e.point, e.normal, e.mu) for e in edges]
    return bodies, contacts, dropped


def object_contact_summary(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> list[dict]:
    """Per object the contact columns of ``piles.objects``: points, ground, touching, supports."""
    edges, _ = pair_contacts(model, data, n)
    rows = [{"contact_points": 0, "ground_contact": False, "touching": set(), "supports": set()} for _ in range(n)]
    for e in edges:
        for me, other in ((e.upper, e.lower), (e.lower, e.upper)):
            if me == GROUND_INDEX:
                continue
            rows[me]["contact_points"] += e.points
            if other == GROUND_INDEX:
                rows[me]["ground_contact"] = True
            else:
                rows[me]["touching"].add(other)
        rows[e.upper]["supports"].add(e.lower)
    return [{**r, "touching": sorted(r["touching"]), "supports": sorted(r["supports"])} for r in rows]
