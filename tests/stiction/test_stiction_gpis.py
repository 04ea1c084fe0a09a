"""Perturbed sampling and the Gaussian Process Implicit Surface (stages.stiction.gpis)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import ConfigError, InputError
from stages.stiction.directions import fibonacci_sphere, uniform_circle
from stages.stiction.gpis import GPIS, perturb_problem, sample_manifold
from stages.stiction.manifold import GRAVITY, ContactForce, StictionProblem, stiction_distances

RADIUS = 40.0  # N


def _ground_problem(dim: int, mu: float = 0.5) -> StictionProblem:
    up = np.eye(dim)[-1]
    return StictionProblem(2.0, np.zeros(dim), (ContactForce(-0.1 * up, up, mu, "support"),))


@pytest.fixture(scope="module")
def sphere() -> GPIS:
    return GPIS.fit(RADIUS * fibonacci_sphere(150), noise=1e-4)  # exact samples: little noise


def test_sphere_level_set_sign_and_normals(sphere: GPIS) -> None:
    probe = fibonacci_sphere(37)  # not the training directions
    assert np.abs(sphere.mean(RADIUS * probe)).max() < 0.01
    assert sphere.mean(0.7 * RADIUS * probe).max() < -0.3
    assert sphere.mean(1.3 * RADIUS * probe).min() > 0.3
    assert sphere.mean(np.zeros((1, 3)))[0] < -0.9
    angles = np.degrees(np.arccos(np.clip((sphere.normal(RADIUS * probe) * probe).sum(1), -1, 1)))
    assert angles.max() < 1.0
    roots = np.array([sphere.ray_root(u) for u in probe])
    assert np.allclose(roots, RADIUS, rtol=1e-3)


def test_mean_variance_and_gradient_agree_with_the_gp(sphere: GPIS) -> None:
    x = np.array([[10.0, -5.0, 30.0], [0.0, 41.0, 2.0]])
    mean, std = sphere.gpr.predict(x / sphere.scale, return_std=True)
    assert np.allclose(sphere.mean(x), mean, atol=1e-10)
    assert np.allclose(sphere.variance(x), std**2, atol=1e-12)
    eps = 1e-4
    fd = np.array([(sphere.mean(x + eps * e) - sphere.mean(x - eps * e)) / (2 * eps) for e in np.eye(3)]).T
    assert np.allclose(sphere.gradient(x), fd, rtol=1e-5, atol=1e-9)
    # Posterior variance collapses at the data and grows away from it.
    assert sphere.variance(RADIUS * fibonacci_sphere(150)[:5]).max() < 1e-3
    assert sphere.variance(np.array([[0.0, 0.0, 5 * RADIUS]]))[0] > 0.5


def test_sphere_extraction_vector_is_the_radius(sphere: GPIS) -> None:
    ev = sphere.extraction_vector()
    assert ev.bounded and ev.magnitude == pytest.approx(RADIUS, rel=1e-3)
    assert np.linalg.norm(ev.vector) == pytest.approx(ev.magnitude)
    assert 0.0 <= ev.potential_variance < 1e-3 and 0.0 < ev.magnitude_std < 1.0


def test_ellipsoid_extraction_vector_is_the_shortest_semi_axis() -> None:
    axes = np.array([30.0, 50.0, 20.0])
    u = fibonacci_sphere(150)
    ev = GPIS.fit(u / np.sqrt(((u / axes) ** 2).sum(1, keepdims=True)), noise=1e-4).extraction_vector()
    assert ev.magnitude == pytest.approx(20.0, rel=5e-3)
    assert abs(ev.direction[2]) > 0.999


def test_ground_object_extraction_matches_coulomb_pulling() -> None:
    """Deterministic samples of a 2 kg object on the ground (mu = 0.5): the GPIS minimum is
    mu m g / sqrt(1 + mu^2) = 8.7743 N at atan(0.5) = 26.57 deg above horizontal."""
    samples = sample_manifold(_ground_problem(2), uniform_circle(64), np.random.default_rng(0))
    assert samples.capped.sum() > 0 and np.all(np.isfinite(samples.points))
    ev = GPIS.fit(samples.points, samples.capped).extraction_vector()
    assert ev.magnitude == pytest.approx(0.5 * 2 * GRAVITY / math.sqrt(1.25), rel=0.01)
    assert math.degrees(math.asin(ev.direction[1])) == pytest.approx(26.57, abs=3.0)


def test_perturbed_sampling_is_seeded_and_spreads() -> None:
    problem = _ground_problem(3)
    dirs = fibonacci_sphere(40)
    kw = dict(sigma_mass=0.1, sigma_mu=0.05, sigma_angle=0.05)
    a = sample_manifold(problem, dirs, np.random.default_rng(7), **kw)
    b = sample_manifold(problem, dirs, np.random.default_rng(7), **kw)
    c = sample_manifold(problem, dirs, np.random.default_rng(8), **kw)
    assert np.array_equal(a.distances, b.distances) and not np.array_equal(a.distances, c.distances)
    nominal = sample_manifold(problem, dirs, np.random.default_rng(7))
    assert np.allclose(nominal.distances, stiction_distances(problem, dirs))
    finite = np.isfinite(nominal.distances) & np.isfinite(a.distances)
    spread = np.abs(a.distances[finite] / nominal.distances[finite] - 1)
    assert 0.0 < np.median(spread) < 0.5 and not np.isnan(a.points).any()
    twice = sample_manifold(problem, dirs, np.random.default_rng(7), repeats=2, **kw)
    assert twice.points.shape == (80, 3)
    p = perturb_problem(problem, np.random.default_rng(1), 0.2, 0.1, 0.1)
    assert p.mass > 0 and all(c.mu >= 0 for c in p.contacts)


def test_sampling_and_fit_reject_bad_arguments() -> None:
    problem = _ground_problem(2)
    with pytest.raises(ConfigError, match="rng"):
        sample_manifold(problem, uniform_circle(8), None)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="sigma_mu"):
        sample_manifold(problem, uniform_circle(8), np.random.default_rng(0), sigma_mu=-0.1)
    with pytest.raises(InputError, match="directions"):
        sample_manifold(problem, fibonacci_sphere(8), np.random.default_rng(0))
    with pytest.raises(InputError, match="finite, non-zero manifold samples"):
        GPIS.fit(np.ones((5, 3)), capped=np.ones(5, bool))
    with pytest.raises(ConfigError, match="length_scale"):
        GPIS.fit(RADIUS * fibonacci_sphere(20), length_scale=0.0)


def test_optimised_fit_learns_the_noise_of_perturbed_samples() -> None:
    """Perturbed samples of the thesis' fig. 5.3 object: the learnt noise exceeds that of
    exact samples, and both fits find an extraction vector near the deterministic one."""
    from stages.stiction.manifold import stiction_distance

    loads = (ContactForce([-0.1, 0.1], [0.6, -0.8], 0.5, "load", 10.0),
             ContactForce([0.1, 0.1], [-0.6, -0.8], 0.5, "load", 10.0))
    problem = StictionProblem(2.0, [0.0, 0.0], (_ground_problem(2).contacts[0],) + loads)
    exact = min(stiction_distance(problem, u) for u in uniform_circle(360))
    noisy = sample_manifold(problem, uniform_circle(48), np.random.default_rng(3), sigma_mass=0.1,
                            sigma_mu=0.05, sigma_angle=0.05, repeats=2)
    fixed = GPIS.fit(noisy.points, noisy.capped)
    learnt = GPIS.fit(noisy.points, noisy.capped, optimize=True)
    assert learnt.noise > 1e-4 and fixed.noise == pytest.approx(1e-2)
    for gpis in (fixed, learnt):
        ev = gpis.extraction_vector()
        assert ev.bounded and ev.magnitude == pytest.approx(exact, rel=0.2)
        assert ev.direction[1] > 0.0  # it pulls upwards, never into the ground
        assert np.isfinite(ev.potential_variance) and ev.potential_variance >= 0.0
