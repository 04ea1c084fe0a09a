"""Near-uniform extraction directions on the circle and the sphere (SPEC B; thesis sec. 5.1).

The thesis samples the stiction manifold along directions "precalculated to provide
approximate uniformity via a spiral-based sampling method": here the Fibonacci (golden
spiral) lattice on S^2 and equally spaced angles on S^1 for planar (R^2) problems. The
last coordinate is always "up" (world z; the planar frame is (x, z)).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import ConfigError, InputError

#: The golden angle pi (3 - sqrt 5) (rad): successive spiral points turn by it in azimuth.
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def _count(n: int, minimum: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < minimum:
        raise ConfigError(f"n must be an integer >= {minimum}, got {n!r}")
    return int(n)


def fibonacci_sphere(n: int) -> NDArray[np.float64]:
    """``n`` near-uniform unit vectors on S^2 by the Fibonacci (golden spiral) lattice.

    Point ``i`` has height ``z_i = 1 - (2 i + 1) / n`` (equal-area bands, so the poles are
    never sampled exactly) and azimuth ``i * GOLDEN_ANGLE``.

    Args:
        n: number of directions (>= 2).

    Returns:
        (n, 3) unit vectors, world frame, z up. Deterministic (no randomness).

    Raises:
        ConfigError: if ``n`` is not an integer >= 2.
    """
    n = _count(n, 2)
    i = np.arange(n, dtype=float)
    z = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = i * GOLDEN_ANGLE
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def uniform_circle(n: int, offset: float = 0.0) -> NDArray[np.float64]:
    """``n`` equally spaced unit vectors on S^1 in the planar (x, z) frame.

    Args:
        n: number of directions (>= 2).
        offset: angle of the first direction from +x towards +z (rad). With the default
            0 and ``n`` divisible by 4 the set contains +x, +z, -x and -z exactly.

    Returns:
        (n, 2) unit vectors ``[cos a, sin a]``.
    """
    n = _count(n, 2)
    if not math.isfinite(offset):
        raise ConfigError(f"offset must be finite, got {offset!r}")
    a = offset + 2.0 * math.pi * np.arange(n) / n
    return np.column_stack([np.cos(a), np.sin(a)])


def directions(n: int, dim: int) -> NDArray[np.float64]:
    """Near-uniform unit vectors for a ``dim``-dimensional force space (2 or 3)."""
    if dim == 2:
        return uniform_circle(n)
    if dim == 3:
        return fibonacci_sphere(n)
    raise ConfigError(f"dim must be 2 or 3, got {dim!r}")


def nearest_neighbour_angles(units: ArrayLike) -> NDArray[np.float64]:
    """Angle (rad) from every unit vector to its nearest other vector of the set.

    Args:
        units: (n, d) unit vectors, n >= 2.

    Raises:
        InputError: if the rows are not finite unit vectors.
    """
    u = np.asarray(units, dtype=float)
    if u.ndim != 2 or u.shape[0] < 2 or not np.all(np.isfinite(u)):
        raise InputError(f"units must be a finite (n >= 2, d) array, got shape {u.shape}")
    if not np.allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-9):
        raise InputError("units must have unit rows")
    cos = u @ u.T
    np.fill_diagonal(cos, -np.inf)  # exclude self-pairs from the max
    return np.arccos(np.clip(cos.max(axis=1), -1.0, 1.0))


def uniformity_ratio(units: ArrayLike) -> float:
    """Largest over smallest nearest-neighbour angle; 1 for a perfectly even set.

    Coincident vectors give ``inf`` (never NaN).
    """
    nn = nearest_neighbour_angles(units)
    smallest = float(nn.min())
    return math.inf if smallest <= 0.0 else float(nn.max()) / smallest
