"""The pull test (stages.tasks.piles.pull) against Coulomb friction, and its bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import InputError
from stages.stiction.manifold import GRAVITY
from stages.tasks.piles.pull import PullParams, PullTest
from tests.tasks.test_piles_contacts import box, scene

pytestmark = pytest.mark.sim
MU, MASS = 0.5, 4.0


@pytest.fixture(scope="module")
def lone_box():
    return scene([box((0.3, 0.2, 0.2), MASS, mu=MU)], [(0, 0, 0.1)], ground_mu=MU)


def _direction(elevation_rad: float) -> np.ndarray:
    return np.array([math.cos(elevation_rad), 0.0, math.sin(elevation_rad)])


@pytest.mark.parametrize("elevation_deg", [0.0, math.degrees(math.atan(MU)), 60.0])
def test_a_box_on_the_ground_breaks_free_at_coulombs_force(lone_box, elevation_deg: float) -> None:
    """F = mu m g / (cos e + mu sin e): MuJoCo's elliptic cones hold to within the bracket."""
    e = math.radians(elevation_deg)
    expected = MU * MASS * GRAVITY / (math.cos(e) + MU * math.sin(e))
    result = PullTest(*lone_box, PullParams()).run(0, _direction(e), 0.8 * expected)
    assert result.status == "moved" and result.baseline_m < 1e-3
    assert result.held_n <= result.force_n <= result.held_n * 1.011
    assert result.force_n == pytest.approx(expected, rel=0.02)


def test_pulling_into_the_ground_never_moves_it(lone_box) -> None:
    result = PullTest(*lone_box, PullParams(max_factor=4.0)).run(0, [0.1, 0.0, -1.0], 50.0)
    assert result.status == "not_moved" and result.force_n == pytest.approx(200.0)


def test_an_object_that_moves_by_itself_is_unstable() -> None:
    model, data = scene([box((0.2, 0.2, 0.2), 2.0)], [(0, 0, 0.5)], settle_s=0.0)  # in mid-air
    result = PullTest(model, data, PullParams()).run(0, [0, 0, 1], 10.0)
    assert result.status == "unstable" and result.force_n == 0.0 and result.baseline_m > 0.005


def test_bad_pull_arguments_are_input_errors(lone_box) -> None:
    test = PullTest(*lone_box, PullParams())
    with pytest.raises(InputError, match="direction"):
        test.run(0, [0.0, 0.0, 0.0], 10.0)
    with pytest.raises(InputError, match="direction"):
        test.run(0, [float("nan"), 0.0, 1.0], 10.0)
    with pytest.raises(InputError, match="start force"):
        test.run(0, [1.0, 0.0, 0.0], 0.0)
