"""Newtonian wrench space stiction manifold of one target object (SPEC B; thesis sec. 5.1).

For an extraction direction ``u`` the manifold lies at distance ``d(u)`` from the origin:
the largest magnitude of a force ``F = t u`` applied at the target's centre of mass (COM)
that its surroundings can still hold in static equilibrium. Forces ``t u`` with
``t < d(u)`` are the manifold interior (no motion); ``t > d(u)`` is the stiction breaking
set ``W_com^sb``. The forces restraining the target (thesis fig. 5.3, 5.4; eq. 5.3):

* its own weight ``m g``, straight down through the COM, always present;
* ``support`` contacts (the target rests on them: ground, another object, the unseen
  contact under the COM): impenetrable, any normal force ``n >= 0`` along the normal
  (pointing into the target), Coulomb friction ``|f| <= mu n``. Lifting away opens them,
  so they add nothing; pushing into one inside its friction cone never moves the target;
* ``load`` contacts (an object rests on the target and on something else): the normal
  force is at most ``N`` (the share of the incident object's net weight, SPEC B) with
  friction ``|f| <= mu n``; it may also drop to 0, so a load that would *help* the motion
  is simply ignored (conservative: the contact opens, like the thesis' "the other will
  contribute to it");
* ``carried`` contacts (an object rests on the target only): it rides along with the
  target (static friction between them is internal), so it is a fixed force ``N`` down.

Every contact takes its friction at the upper bound the equilibrium allows (SPEC B, "a
conservative upper bound (Newtonian, maximum friction)"). ``d(u)`` is the optimum of a
linear programme; friction cones are exact in the plane and, in space, inscribed polygonal
cones whose first edge is aligned against the sliding direction, which is exact whenever
one contact's friction decides the motion (at most ``1 - cos(pi/K)`` low otherwise).

Results: ``math.inf`` where no force along ``u`` can move the target (pushing into an
impenetrable support inside its friction cone, thesis "third case"); ``0.0`` where the
contacts cannot even hold it at rest (then :func:`holds_at_rest` is False). Never NaN.

Coordinates: world frame axes, last coordinate up (x, y, z in space; x, z in the plane),
positions in m, forces in N, torques in N m about the COM. In the plane a torque is the
world-y component of the embedded 3-D torque, ``tau_y = r_z f_x - r_x f_z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import InputError, StageError
from stages.stiction.lp import LpResult, minimise

#: Standard gravity (m/s^2).
GRAVITY = 9.81
#: Edges of the polygonal friction cone used in space (the plane is exact).
CONE_EDGES = 16

ContactKind = Literal["support", "load", "carried"]
FloatArray = NDArray[np.float64]


def _finite_vector(value: ArrayLike, name: str, dims: tuple[int, ...] = (2, 3)) -> FloatArray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or arr.shape[0] not in dims or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be a finite vector of length {' or '.join(map(str, dims))}, got {value!r}")
    return arr


def _unit(value: ArrayLike, name: str, dims: tuple[int, ...] = (2, 3)) -> FloatArray:
    arr = _finite_vector(value, name, dims)
    norm = float(np.linalg.norm(arr))
    if norm < 1e-12:
        raise InputError(f"{name} must be a non-zero vector, got {arr.tolist()}")
    return arr / norm


def _non_negative(value: float, name: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise InputError(f"{name} must be finite and >= 0, got {value!r}")
    return v


@dataclass(frozen=True)
class ContactForce:
    """One contact acting on the target, as seen from the target.

    Attributes:
        point: contact point, world frame (m).
        normal: unit direction of the normal force *on the target* (into the target); it is
            normalised on construction. For a ``carried`` contact it is the direction of
            the fixed force (straight down for a load whose only support is the target).
        mu: Coulomb friction coefficient (>= 0, dimensionless).
        kind: ``"support"``, ``"load"`` or ``"carried"`` (see the module docstring).
        magnitude: maximum normal force (``load``) or fixed force (``carried``) in N; not
            used by a ``support``, whose normal force is unbounded.
    """

    point: FloatArray
    normal: FloatArray
    mu: float
    kind: ContactKind
    magnitude: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _finite_vector(self.point, "contact point"))
        object.__setattr__(self, "normal", _unit(self.normal, "contact normal", (self.point.shape[0],)))
        object.__setattr__(self, "mu", _non_negative(self.mu, "friction coefficient mu"))
        object.__setattr__(self, "magnitude", _non_negative(self.magnitude, "contact force magnitude"))
        if self.kind not in ("support", "load", "carried"):
            raise InputError(f"contact kind must be support, load or carried, got {self.kind!r}")


@dataclass(frozen=True)
class StictionProblem:
    """The target object and every contact acting on it.

    Attributes:
        mass: target mass (kg, > 0).
        com: centre of mass, world frame (m); its length (2 or 3) sets the dimension.
        contacts: the contacts acting on the target.
        gravity: gravitational acceleration (m/s^2, > 0).
    """

    mass: float
    com: FloatArray
    contacts: tuple[ContactForce, ...] = field(default_factory=tuple)
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        m = float(self.mass)
        if not math.isfinite(m) or m <= 0.0:
            raise InputError(f"mass must be finite and > 0 kg, got {self.mass!r}")
        if not math.isfinite(float(self.gravity)) or float(self.gravity) <= 0.0:
            raise InputError(f"gravity must be finite and > 0 m/s^2, got {self.gravity!r}")
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "com", _finite_vector(self.com, "com"))
        object.__setattr__(self, "contacts", tuple(self.contacts))
        for c in self.contacts:
            if c.point.shape != self.com.shape:
                raise InputError(f"contact point {c.point.tolist()} has another dimension than com {self.com.tolist()}")

    @property
    def dim(self) -> int:
        """2 for a planar (x, z) problem, 3 for a spatial one."""
        return int(self.com.shape[0])

    @property
    def weight(self) -> float:
        """Own weight ``m g`` (N)."""
        return self.mass * float(self.gravity)


def _torque(r: FloatArray, f: FloatArray) -> FloatArray:
    """Torque of force ``f`` at offset ``r``: 3-D cross product, or planar ``tau_y``."""
    if r.shape[0] == 2:
        return np.array([r[1] * f[0] - r[0] * f[1]])
    return _cross(r, f)


def _cross(a: FloatArray, b) -> FloatArray:
    """3-D cross product of two vectors: ``np.cross`` without its 40 us of axis handling,
    which added up to a tenth of a pile's stiction labelling."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _cone_edges(c: ContactForce, slide: FloatArray, edges: int) -> FloatArray:
    """Generators (K, D) of the contact's friction cone, each with unit normal part.

    ``slide`` is the force-space direction of the attempted motion; the first edge of a
    spatial cone points against its tangential part so that this friction is exact.
    """
    nu = c.normal
    if nu.shape[0] == 2:
        tangent = np.array([-nu[1], nu[0]])
        return np.array([nu + c.mu * tangent, nu - c.mu * tangent])
    a = -(slide - (slide @ nu) * nu)
    if np.linalg.norm(a) < 1e-9:  # motion along the normal: any tangent will do
        a = _cross(nu, [1.0, 0.0, 0.0] if abs(nu[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = _cross(nu, a)
    theta = 2.0 * math.pi * np.arange(edges) / edges
    return nu + c.mu * (np.outer(np.cos(theta), a) + np.outer(np.sin(theta), b))


def _solve(problem: StictionProblem, direction: FloatArray | None, with_torque: bool, edges: int) -> float:
    """Largest ``t`` with ``t * direction`` held in equilibrium (``direction=None``: rest)."""
    d = problem.dim
    rows = d + (({2: 1, 3: 3}[d]) if with_torque else 0)
    slide = np.zeros(d) if direction is None else direction[:d]
    fixed = np.zeros(rows)
    fixed[d - 1] = -problem.weight  # gravity through the COM: no torque about it
    columns: list[FloatArray] = []
    bounded: list[tuple[int, int, float]] = []  # (first column, count, max normal force)
    for c in problem.contacts:
        arm = c.point - problem.com
        if c.kind == "carried":
            force = c.magnitude * c.normal
            fixed[:d] += force
            if with_torque:
                fixed[d:] += _torque(arm, force)
            continue
        gens = _cone_edges(c, slide, edges)
        start = len(columns)
        for g in gens:
            columns.append(np.concatenate([g, _torque(arm, g)]) if with_torque else g)
        if c.kind == "load":
            bounded.append((start, len(gens), c.magnitude))
    n_lambda = len(columns)
    t_column = np.zeros((rows, 1)) if direction is None else direction.reshape(rows, 1)
    lam = np.array(columns).T if n_lambda else np.zeros((rows, 0))
    a_eq = np.hstack([t_column, lam])
    a_ub = np.zeros((len(bounded), 1 + n_lambda))
    b_ub = np.zeros(len(bounded))
    for row, (start, count, cap) in enumerate(bounded):
        a_ub[row, 1 + start : 1 + start + count] = 1.0
        b_ub[row] = cap
    cost = np.zeros(1 + n_lambda)
    cost[0] = -1.0

    def run(t_max: float | None) -> LpResult:
        upper = np.full(1 + n_lambda, np.inf)
        upper[0] = np.inf if t_max is None else t_max
        return minimise(cost, a_eq, -fixed, a_ub, b_ub, np.zeros(1 + n_lambda), upper)

    if direction is None:
        return 0.0 if run(0.0).status == 0 else -1.0
    res = run(None)
    if res.status == 3:
        return math.inf
    if res.status in (2, 4):
        # The caller checked t = 0 is feasible, so "infeasible (or unbounded)" is HiGHS
        # failing to tell unboundedness: bound t far beyond any load and look again.
        big = 1e6 * (problem.weight + sum(c.magnitude for c in problem.contacts) + 1.0)
        res = run(big)
        if res.status == 0 and res.x[0] >= 0.999 * big:
            return math.inf
        if res.status == 2:
            # Still infeasible even at t = 0: the rest check's friction polygons (any tangent)
            # held the object, the ones turned to this direction cannot, as both are inscribed
            # in the cone and differ by up to 1 - cos(pi/K). Such an object is on the edge of
            # sliding: it breaks free at once.
            return 0.0
    if res.status != 0:
        raise StageError(f"stiction linear programme failed: HiGHS status {res.status} (lp.py)")
    return max(0.0, float(res.x[0]))


def _edges(edges: int) -> int:
    if isinstance(edges, bool) or not isinstance(edges, (int, np.integer)) or edges < 3:
        raise InputError(f"cone_edges must be an integer >= 3, got {edges!r}")
    return int(edges)


def holds_at_rest(problem: StictionProblem, with_torque: bool = False) -> bool:
    """Whether the contacts can hold the target in equilibrium with no applied wrench.

    Args:
        problem: the target and its contacts.
        with_torque: also require the moments about the COM to balance (6-D version).
    """
    return _solve(problem, None, with_torque, CONE_EDGES) >= 0.0


def _gauge(problem: StictionProblem, direction: FloatArray, with_torque: bool, edges: int) -> float:
    # The held set is convex, so when it contains the origin the held magnitudes along a
    # direction form [0, d]; when it does not, the target is already moving: 0.
    if not holds_at_rest(problem, with_torque):
        return 0.0
    return _solve(problem, direction, with_torque, _edges(edges))


def stiction_distance(problem: StictionProblem, direction: ArrayLike, cone_edges: int = CONE_EDGES) -> float:
    """Force (N) along ``direction`` at the COM that breaks stiction: ``d(u)``.

    Translation only: the target is assumed not to tip (its support resists moments), as
    in the thesis' R^3 force-space manifold. ``direction`` is normalised first.

    Returns:
        ``d(u) >= 0`` in N; ``math.inf`` if no force along ``u`` moves it; ``0.0`` if it
        cannot rest at all.
    """
    u = _unit(direction, "direction", (problem.dim,))
    return _gauge(problem, u, False, cone_edges)


def stiction_distances(problem: StictionProblem, directions: ArrayLike, cone_edges: int = CONE_EDGES) -> FloatArray:
    """:func:`stiction_distance` for every row of ``directions`` (n, dim); returns (n,) N."""
    dirs = np.asarray(directions, dtype=float)
    if dirs.ndim != 2 or dirs.shape[1] != problem.dim:
        raise InputError(f"directions must have shape (n, {problem.dim}), got {dirs.shape}")
    if not holds_at_rest(problem):
        return np.zeros(dirs.shape[0])
    units = [_unit(u, "direction", (problem.dim,)) for u in dirs]
    return np.array([_solve(problem, u, False, _edges(cone_edges)) for u in units])


def stiction_distance_wrench(problem: StictionProblem, direction: ArrayLike, cone_edges: int = CONE_EDGES) -> float:
    """Magnitude along a wrench direction ``[f; tau]`` at the COM that breaks stiction.

    The 6-D (planar: 3-D ``[f_x, f_z, tau_y]``) version of :func:`stiction_distance`: the
    torques of the offset contacts about the COM must balance too, so tipping counts as
    motion. This is meaningful when the supports span the COM (several support points); a
    single point contact cannot resist a moment and gives 0 for most directions. The
    direction is normalised in raw ``[N, N m]`` units (a 1 m characteristic length).

    Returns:
        The magnitude (same units as the normalised direction); ``inf``/``0.0`` as above.
    """
    size = {2: 3, 3: 6}[problem.dim]
    w = _unit(direction, "wrench direction", (size,))
    return _gauge(problem, w, True, cone_edges)
