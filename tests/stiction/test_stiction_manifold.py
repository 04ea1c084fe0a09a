"""Newtonian stiction manifold (stages.stiction.manifold), figure 5.3 of the thesis first."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import InputError
from stages.stiction.directions import fibonacci_sphere, uniform_circle
from stages.stiction.manifold import (
    GRAVITY,
    ContactForce,
    StictionProblem,
    holds_at_rest,
    stiction_distance,
    stiction_distance_wrench,
    stiction_distances,
)

MU = 0.5
G = GRAVITY


def _ground(dim: int, depth: float = 0.1, x: float = 0.0) -> ContactForce:
    up = np.eye(dim)[-1]
    point = -depth * up
    point[0] = x
    return ContactForce(point, up, MU, "support")


def test_figure_5_3_central_object_with_two_leaning_loads() -> None:
    """Thesis fig. 5.3 in R^2: a 2 kg object on the ground, objects 1 (left) and 3 (right)
    leaning on its upper corners, each also standing on the ground (so they do not ride
    along). Each presses with 10 N along (+-0.6, -0.8); mu = 0.5 everywhere.

    Lift (+z): the ground contact breaks. Each load resists with the vertical part of its
    normal force, 0.8 * 10 = 8 N, plus that of its friction, 0.6 * (0.5 * 10) = 3 N; the
    horizontal parts, +-(6 - 0.8 * 5) = +-2 N, cancel. Lift = 19.62 + 2 * (8 + 3) = 41.62 N.

    Sideways (+x): force balance F = mu m g - sum_i (L_ix + mu L_iz) with the ground normal
    m g - sum L_iz. Object 3 (pushed into): normal -(-6 + 0.5 * -8) = 10 N, friction
    5 * (0.8 - 0.5 * 0.6) = 2.5 N: 12.5 N. Object 1 (moved away from): normal -(6 - 4) = -2 N,
    friction 5 * (0.8 + 0.5 * 0.6) = 5.5 N: 3.5 N > 0, so it stays pressed. F = 9.81 + 12.5
    + 3.5 = 25.81 N, and the same to the left by symmetry.

    Down (-z): into the impenetrable ground, never moves: inf.
    """
    loads = (ContactForce([-0.1, 0.1], [0.6, -0.8], MU, "load", 10.0),
             ContactForce([0.1, 0.1], [-0.6, -0.8], MU, "load", 10.0))
    problem = StictionProblem(2.0, [0.0, 0.0], (_ground(2),) + loads)
    assert stiction_distance(problem, [0, 1]) == pytest.approx(19.62 + 2 * (8 + 3), abs=1e-9)
    assert stiction_distance(problem, [1, 0]) == pytest.approx(9.81 + 12.5 + 3.5, abs=1e-9)
    assert stiction_distance(problem, [-1, 0]) == pytest.approx(25.81, abs=1e-9)
    assert stiction_distance(problem, [0, -1]) == math.inf
    # All around: never NaN, never free, infinite only when pushing into the ground, and
    # the cheapest pull (23.09 N, about 26.6 deg above horizontal) beats both axes.
    dirs = uniform_circle(72)
    d = stiction_distances(problem, dirs)
    assert not np.isnan(d).any() and d.min() > 0
    assert np.all(dirs[np.isinf(d), 1] < 0)
    assert d.min() == pytest.approx(23.09, abs=0.05) and d.min() < 25.81


def test_figure_5_3_with_loads_carried_on_top() -> None:
    """The same pile with 1 kg and 0.5 kg resting only on top of the 2 kg object: they ride
    along. Lift = own weight + both loads = 3.5 * 9.81 = 34.335 N; sideways = the ground
    friction of the total weight, 0.5 * 34.335 = 17.1675 N; down = inf."""
    loads = (ContactForce([-0.05, 0.1], [0, -1], MU, "carried", 1.0 * G),
             ContactForce([0.05, 0.1], [0, -1], MU, "carried", 0.5 * G))
    problem = StictionProblem(2.0, [0.0, 0.0], (_ground(2),) + loads)
    assert stiction_distance(problem, [0, 1]) == pytest.approx(3.5 * G, abs=1e-9)
    assert stiction_distance(problem, [1, 0]) == pytest.approx(0.5 * 3.5 * G, abs=1e-9)
    assert stiction_distance(problem, [-1, 0]) == pytest.approx(0.5 * 3.5 * G, abs=1e-9)
    assert stiction_distance(problem, [0, -1]) == math.inf


def test_flat_shared_load_adds_its_own_friction_when_sliding() -> None:
    """A 10 N load pressing straight down but held elsewhere: lift 19.62 + 10; sliding
    meets the ground friction 0.5 * 29.62 plus the load's friction 0.5 * 10 = 19.81 N."""
    load = ContactForce([0.0, 0.1], [0, -1], MU, "load", 10.0)
    problem = StictionProblem(2.0, [0.0, 0.0], (_ground(2), load))
    assert stiction_distance(problem, [0, 1]) == pytest.approx(29.62, abs=1e-9)
    assert stiction_distance(problem, [1, 0]) == pytest.approx(0.5 * 29.62 + 5.0, abs=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_single_object_on_the_ground_matches_coulomb(dim: int) -> None:
    """|F_h| + mu F_z = mu m g on the boundary: d(u) = mu w / (|u_h| + mu u_z); the
    smallest pull is mu w / sqrt(1 + mu^2) = 8.7743 N at atan(mu) = 26.57 deg above horizontal."""
    w = 2.0 * G
    problem = StictionProblem(2.0, np.zeros(dim), (_ground(dim),))
    dirs = uniform_circle(720) if dim == 2 else fibonacci_sphere(300)
    d = stiction_distances(problem, dirs)
    h, z = np.linalg.norm(dirs[:, :-1], axis=1), dirs[:, -1]
    finite = h + MU * z > 1e-9
    assert np.allclose(d[finite], MU * w / (h + MU * z)[finite], rtol=1e-9)
    assert np.all(np.isinf(d[~finite]))  # inside the downward friction cone
    best = int(np.argmin(d))
    assert d[best] == pytest.approx(MU * w / math.sqrt(1 + MU**2), rel=1e-3 if dim == 3 else 1e-4)
    elevation = math.degrees(math.asin(dirs[best, -1]))
    assert elevation == pytest.approx(math.degrees(math.atan(MU)), abs=0.6 if dim == 2 else 3.0)


def test_wrench_version_counts_tipping() -> None:
    """Supports 0.2 m apart, 0.1 m below the COM: sliding needs mu m g = 9.81 N (the two
    normals shift to balance the friction moment 0.981 N m < 1.962); a pure moment tips it
    at m g * 0.1 m = 1.962 N m either way."""
    problem = StictionProblem(2.0, [0.0, 0.0], (_ground(2, x=-0.1), _ground(2, x=0.1)))
    assert holds_at_rest(problem, with_torque=True)
    assert stiction_distance_wrench(problem, [1, 0, 0]) == pytest.approx(9.81, abs=1e-9)
    assert stiction_distance_wrench(problem, [0, 0, 1]) == pytest.approx(1.962, abs=1e-9)
    assert stiction_distance_wrench(problem, [0, 0, -1]) == pytest.approx(1.962, abs=1e-9)
    assert stiction_distance_wrench(problem, [0, -1, 0]) == math.inf


def test_an_object_that_cannot_rest_breaks_free_at_zero() -> None:
    """On a 45 deg slope with mu = 0.5 it slides by itself: every distance is 0, never NaN."""
    slope = ContactForce([0.0, -0.1], [-math.sqrt(0.5), math.sqrt(0.5)], MU, "support")
    problem = StictionProblem(1.0, [0.0, 0.0], (slope,))
    assert not holds_at_rest(problem)
    assert np.all(stiction_distances(problem, uniform_circle(8)) == 0.0)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"mass": 0.0}, "mass"), ({"mass": -1.0}, "mass"), ({"mass": float("nan")}, "mass"),
])
def test_bad_mass_is_rejected(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        StictionProblem(com=[0.0, 0.0], **kwargs)


def test_bad_contacts_and_directions_are_rejected() -> None:
    with pytest.raises(InputError, match="friction coefficient mu.*-0.1"):
        ContactForce([0, 0], [0, 1], -0.1, "support")
    with pytest.raises(InputError, match="non-zero"):
        ContactForce([0, 0], [0, 0], 0.5, "support")
    with pytest.raises(InputError, match="kind"):
        ContactForce([0, 0], [0, 1], 0.5, "glue")  # type: ignore[arg-type]
    problem = StictionProblem(1.0, [0.0, 0.0], (_ground(2),))
    with pytest.raises(InputError, match="direction"):
        stiction_distance(problem, [0.0, 0.0])
    with pytest.raises(InputError, match="direction"):
        stiction_distance(problem, [1.0, 0.0, 0.0])
