"""Fibonacci sphere and circle directions (stages.stiction.directions)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError
from stages.stiction.directions import fibonacci_sphere, nearest_neighbour_angles, uniform_circle, uniformity_ratio


@pytest.mark.parametrize("n", [50, 200, 1000])
def test_fibonacci_sphere_is_near_uniform(n: int) -> None:
    u = fibonacci_sphere(n)
    assert u.shape == (n, 3)
    assert np.allclose(np.linalg.norm(u, axis=1), 1.0)
    assert uniformity_ratio(u) < 1.5  # measured 1.11-1.14 for these n
    assert np.linalg.norm(u.mean(axis=0)) < 0.01
    # Equal-area bands: as many points above as below any latitude through the centre.
    assert abs(int((u[:, 2] > 0).sum()) - n // 2) <= 1
    # The typical spacing matches the area per point, sqrt(4 pi / n).
    assert np.median(nearest_neighbour_angles(u)) == pytest.approx(np.sqrt(4 * np.pi / n), rel=0.2)


def test_uniform_circle_contains_the_axes() -> None:
    u = uniform_circle(8)
    assert uniformity_ratio(u) == pytest.approx(1.0)
    for axis in ([1, 0], [0, 1], [-1, 0], [0, -1]):
        assert np.min(np.linalg.norm(u - axis, axis=1)) < 1e-12


def test_bad_counts_are_config_errors() -> None:
    for n in (1, 0, 2.5, True):
        with pytest.raises(ConfigError, match="n must be"):
            fibonacci_sphere(n)  # type: ignore[arg-type]
