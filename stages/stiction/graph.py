"""Directed wrench graph of a pile at rest and top-down net weights (SPEC B; thesis sec. 5.1).

Nodes are objects (mass in kg, centre of mass in m, world frame, last coordinate up) plus
the ground. A :class:`Contact` is an edge from an object *resting* on another to its
*support* (the ground is the node :data:`GROUND`). Net weights go top-down: an object
nothing rests on has ``w = m g``; every other object adds the loads of the objects
resting on it. An object with no detected support stands on an *unseen* contact directly
under its COM (thesis: "the entirety of its weight is supported by some unseen contact").

Load sharing (the thesis leaves it open; SPEC B: the normal force is the incident
object's net weight ``w_net``). A resting object with ``k`` supports gives support ``j``
the normal force ``N_j = s_j w_net`` with shares ``s_j`` chosen by ``sharing``:

* ``"lever"`` (default): ``s_j`` inversely proportional to the horizontal distance from the
  object's COM to contact ``j`` (the lever rule, exact for two supports either side of
  the COM); contacts within 1 mm horizontally of the COM share everything equally;
* ``"equal"``: ``s_j = 1 / k``;
* ``"full"``: ``s_j = 1`` (the thesis' literal conservative bound; the total exceeds the
  weight when ``k > 1``).

What a support receives vertically: an object with a single support passes its whole
net weight down (in equilibrium normal and friction together carry it); with several
supports each receives the vertical part ``N_j n_up`` of its normal force.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import ConfigError, InputError
from stages.stiction.manifold import GRAVITY, ContactForce, StictionProblem

#: Name of the ground node; no object may use it.
GROUND = "ground"
#: Horizontal distance (m) below which a contact counts as directly under the COM.
UNDER_COM_M = 1e-3

Sharing = Literal["lever", "equal", "full"]


@dataclass(frozen=True)
class Body:
    """An object of the pile: ``name``, ``mass`` (kg, > 0), ``com`` (world frame, m)."""

    name: str
    mass: float
    com: NDArray[np.float64]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or self.name == GROUND:
            raise InputError(f"body name must be a non-empty string other than {GROUND!r}, got {self.name!r}")
        m = float(self.mass)
        if not math.isfinite(m) or m <= 0.0:
            raise InputError(f"mass of body {self.name!r} must be finite and > 0 kg, got {self.mass!r}")
        com = np.asarray(self.com, dtype=float)
        if com.ndim != 1 or com.shape[0] not in (2, 3) or not np.all(np.isfinite(com)):
            raise InputError(f"com of body {self.name!r} must be a finite 2- or 3-vector, got {self.com!r}")
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "com", com)


@dataclass(frozen=True)
class Contact:
    """Edge ``upper -> lower``: ``upper`` rests on ``lower`` (a body name or GROUND).

    Attributes:
        upper: name of the resting object.
        lower: name of its support, or :data:`GROUND`.
        point: contact point, world frame (m).
        normal: direction in which ``lower`` pushes ``upper`` (normalised; its vertical
            component must not be negative: a support pushes up or sideways).
        mu: Coulomb friction coefficient at this contact (>= 0).
        unseen: True for the contact assumed under the COM of an unsupported object.
    """

    upper: str
    lower: str
    point: NDArray[np.float64]
    normal: NDArray[np.float64]
    mu: float
    unseen: bool = False

    def __post_init__(self) -> None:
        if self.upper == self.lower:
            raise InputError(f"contact of {self.upper!r} with itself")
        if self.upper == GROUND:
            raise InputError("the ground cannot rest on anything (contact upper is 'ground')")
        point = np.asarray(self.point, dtype=float)
        normal = np.asarray(self.normal, dtype=float)
        where = f"contact {self.upper!r} -> {self.lower!r}"
        if point.ndim != 1 or point.shape != normal.shape or not np.all(np.isfinite(point)):
            raise InputError(f"{where}: point must be finite and shaped like normal, got {self.point!r}")
        norm = float(np.linalg.norm(normal)) if np.all(np.isfinite(normal)) else 0.0
        if norm < 1e-12:
            raise InputError(f"{where}: normal must be finite and non-zero, got {self.normal!r}")
        normal = normal / norm
        if normal[-1] < -1e-9:
            raise InputError(f"{where}: normal {normal.tolist()} points down; "
                             "it must point from the support into the resting object")
        mu = float(self.mu)
        if not math.isfinite(mu) or mu < 0.0:
            raise InputError(f"{where}: friction coefficient mu must be finite and >= 0, got {self.mu!r}")
        object.__setattr__(self, "point", point)
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "mu", mu)


class WrenchGraph:
    """The directed wrench graph of a pile, with net weights and contact normal forces.

    Args:
        bodies: the objects (unique names; one dimension, 2 or 3, for all).
        contacts: edges from resting objects to their supports.
        gravity: m/s^2.
        sharing: how a load with several supports is divided (module docstring).
        unseen_mu: friction coefficient of an unseen support.
        unseen_depth: how far (m) below the COM the unseen support is placed.

    Raises:
        InputError: unknown or duplicate names, mixed dimensions, a cycle of supports.
        ConfigError: an unknown ``sharing`` or a bad ``unseen_mu``/``unseen_depth``.
    """

    def __init__(self, bodies: Sequence[Body], contacts: Sequence[Contact], *, gravity: float = GRAVITY,
                 sharing: Sharing = "lever", unseen_mu: float = 0.5, unseen_depth: float = 0.0) -> None:
        if sharing not in ("lever", "equal", "full"):
            raise ConfigError(f"sharing must be 'lever', 'equal' or 'full', got {sharing!r}")
        for name, value in (("unseen_mu", unseen_mu), ("unseen_depth", unseen_depth)):
            if not math.isfinite(float(value)) or float(value) < 0.0:
                raise ConfigError(f"{name} must be finite and >= 0, got {value!r}")
        if not math.isfinite(float(gravity)) or float(gravity) <= 0.0:
            raise ConfigError(f"gravity must be finite and > 0 m/s^2, got {gravity!r}")
        self.gravity = float(gravity)
        self.sharing: Sharing = sharing
        self.bodies: dict[str, Body] = {}
        for b in bodies:
            if b.name in self.bodies:
                raise InputError(f"duplicate body name {b.name!r}")
            self.bodies[b.name] = b
        if not self.bodies:
            raise InputError("a wrench graph needs at least one body")
        dims = {b.com.shape[0] for b in self.bodies.values()}
        if len(dims) != 1:
            raise InputError(f"all bodies must share one dimension, got {sorted(dims)}")
        self.dim = dims.pop()
        edges = list(contacts)
        for c in edges:
            for end in (c.upper, c.lower):
                if end != GROUND and end not in self.bodies:
                    raise InputError(f"contact refers to unknown body {end!r}")
            if c.point.shape[0] != self.dim:
                raise InputError(f"contact {c.upper!r} -> {c.lower!r} has dimension "
                                 f"{c.point.shape[0]}, the bodies {self.dim}")
        up = np.eye(self.dim)[-1]
        supported = {c.upper for c in edges}
        for name, b in self.bodies.items():
            if name not in supported:
                edges.append(Contact(name, GROUND, b.com - unseen_depth * up, up, float(unseen_mu), unseen=True))
        self.contacts: tuple[Contact, ...] = tuple(edges)
        self._order = self._top_down()
        self._normal, self._net = self._propagate()

    def supports_of(self, name: str) -> list[int]:
        """Indices into :attr:`contacts` of the edges ``name -> support``."""
        return [i for i, c in enumerate(self.contacts) if c.upper == name]

    def loads_on(self, name: str) -> list[int]:
        """Indices into :attr:`contacts` of the edges ``load -> name``."""
        return [i for i, c in enumerate(self.contacts) if c.lower == name]

    def order(self) -> list[str]:
        """Body names top-down: every object comes after all objects resting on it."""
        return list(self._order)

    def net_weights(self) -> dict[str, float]:
        """Net weight (N) of every body: own weight plus what rests on it."""
        return dict(self._net)

    def normal_forces(self) -> NDArray[np.float64]:
        """Normal force magnitude (N) of every contact, aligned with :attr:`contacts`."""
        return self._normal.copy()

    def _top_down(self) -> list[str]:
        # Kahn's algorithm on the support edges: an object is ready once nothing unprocessed rests on it.
        pending = {name: 0 for name in self.bodies}
        for c in self.contacts:
            if c.lower != GROUND:
                pending[c.lower] += 1
        ready = sorted(n for n, k in pending.items() if k == 0)
        order: list[str] = []
        while ready:
            name = ready.pop(0)
            order.append(name)
            for i in self.supports_of(name):
                lower = self.contacts[i].lower
                if lower != GROUND:
                    pending[lower] -= 1
                    if pending[lower] == 0:
                        ready.append(lower)
        if len(order) != len(self.bodies):
            cyclic = sorted(set(self.bodies) - set(order))
            raise InputError(f"the support edges form a cycle among {cyclic}")
        return order

    def _shares(self, name: str, idx: list[int]) -> NDArray[np.float64]:
        if self.sharing == "full":
            return np.ones(len(idx))
        if self.sharing == "equal" or len(idx) == 1:
            return np.full(len(idx), 1.0 / len(idx))
        com = self.bodies[name].com
        h = np.array([np.linalg.norm((self.contacts[i].point - com)[:-1]) for i in idx])
        under = h < UNDER_COM_M
        weights = under.astype(float) if under.any() else 1.0 / h
        return weights / weights.sum()

    def _propagate(self) -> tuple[NDArray[np.float64], dict[str, float]]:
        normal = np.zeros(len(self.contacts))
        received: dict[str, float] = defaultdict(float)
        net: dict[str, float] = {}
        for name in self._order:
            w = float(self.bodies[name].mass * self.gravity + received[name])
            net[name] = w
            idx = self.supports_of(name)
            shares = self._shares(name, idx)
            for i, s in zip(idx, shares):
                c = self.contacts[i]
                normal[i] = s * w
                # A single support carries the whole weight; several take their normals' vertical parts.
                received[c.lower] += w if len(idx) == 1 else normal[i] * max(0.0, float(c.normal[-1]))
        return normal, net

    def problem(self, target: str) -> StictionProblem:
        """The contacts acting on ``target``, ready for :mod:`stages.stiction.manifold`.

        Supports become ``support`` contacts; an object resting on ``target`` alone rides
        along (``carried``: its net weight, straight down); one that also rests elsewhere is
        a ``load`` of at most its normal force, pressing along ``-normal``.
        """
        if target not in self.bodies:
            raise InputError(f"unknown target body {target!r}")
        up = np.eye(self.dim)[-1]
        forces: list[ContactForce] = []
        for i in self.supports_of(target):
            c = self.contacts[i]
            forces.append(ContactForce(c.point, c.normal, c.mu, "support"))
        for i in self.loads_on(target):
            c = self.contacts[i]
            if len(self.supports_of(c.upper)) == 1:
                forces.append(ContactForce(c.point, -up, c.mu, "carried", self._net[c.upper]))
            else:
                forces.append(ContactForce(c.point, -c.normal, c.mu, "load", float(self._normal[i])))
        b = self.bodies[target]
        return StictionProblem(b.mass, b.com, tuple(forces), self.gravity)
