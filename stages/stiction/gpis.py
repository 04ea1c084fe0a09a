"""Uncertain stiction manifold as a Gaussian Process Implicit Surface (SPEC B; thesis sec. 2.4, 5.2).

Sampling: for every extraction direction the target's mass, the loads' weights, every
friction coefficient and every contact normal are perturbed about normal distributions
(thesis fig. 5.6) and :func:`~stages.stiction.manifold.stiction_distance` gives one
manifold sample. Directions that never move the target (``inf``) are *capped*: kept as
surface samples at a large finite distance ``cap`` (default 3 times the median finite
sample; longer finite samples are capped too) and flagged, so the implicit surface stays closed there instead of collapsing to
the prior mean, and an extraction found at the cap is reported as unbounded.

Fit (Dragiev et al. via the thesis): points are scaled by ``s`` (N, the median sample
distance) so the surface has size ~1; surface samples get potential 0, points ``offset``
outside along each sample's ray get +1, the origin and points down each ray get down to
-1 (see :func:`_off_surface`; the ray stands in for the unknown normal: the held set is
convex and contains the origin, so every ray leaves it exactly once). scikit-learn's GaussianProcessRegressor with
``C * RBF`` and a fixed noise ``alpha = s_n^2`` gives the posterior mean
``k*^T (K + s_n^2 I)^-1 y`` and variance ``k(x*, x*) - k*^T (K + s_n^2 I)^-1 k*``; the
gradient of the mean (analytic for the RBF kernel) is the outward surface normal.

Extraction vector: the point of the zero level set closest to the origin, found by
root-finding the mean along every sample ray, then refining the best ray's direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq, minimize, minimize_scalar
from scipy.spatial import cKDTree
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from pipeline.errors import ConfigError, InputError
from stages.stiction.manifold import CONE_EDGES, ContactForce, StictionProblem, stiction_distance

# scikit-learn and SciPy's optimisers are imported where they are used: every stage process
# imports this module (for the stiction params section), and they take about 1.5 s to import.
FloatArray = NDArray[np.float64]


def _sigma(value: float, name: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ConfigError(f"{name} must be finite and >= 0, got {value!r}")
    return v


def _generator(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng must be a seeded numpy.random.Generator, got {rng!r}")
    return rng


def _tilt(normal: FloatArray, angle: float, rng: np.random.Generator) -> FloatArray:
    """Rotate a unit normal by ``angle`` (rad): in the plane, or about a random axis normal to it."""
    if normal.shape[0] == 2:
        c, s = math.cos(angle), math.sin(angle)
        return np.array([c * normal[0] - s * normal[1], s * normal[0] + c * normal[1]])
    axis = np.cross(normal, rng.standard_normal(3))
    axis /= max(np.linalg.norm(axis), 1e-12)
    return normal * math.cos(angle) + np.cross(axis, normal) * math.sin(angle)


def perturb_problem(problem: StictionProblem, rng: np.random.Generator, sigma_mass: float = 0.0,
                    sigma_mu: float = 0.0, sigma_angle: float = 0.0) -> StictionProblem:
    """One draw of the uncertain problem (thesis fig. 5.6).

    Args:
        problem: the nominal problem.
        rng: seeded generator (None is an error).
        sigma_mass: relative standard deviation of the target mass and of every load or
            carried weight (e.g. 0.1 = 10 %); draws are clipped at 1 % of the mass, 0 for loads.
        sigma_mu: absolute standard deviation of every friction coefficient (clipped at 0).
        sigma_angle: standard deviation (rad) of the tilt of every support and load normal
            (a carried load stays vertical: its weight is its weight).
    """
    rng = _generator(rng)
    sm, su, sa = (_sigma(sigma_mass, "sigma_mass"), _sigma(sigma_mu, "sigma_mu"),
                  _sigma(sigma_angle, "sigma_angle"))
    mass = problem.mass * max(0.01, 1.0 + sm * rng.standard_normal())
    contacts = []
    for c in problem.contacts:
        normal = c.normal if c.kind == "carried" else _tilt(c.normal, sa * rng.standard_normal(), rng)
        contacts.append(ContactForce(c.point, normal, max(0.0, c.mu + su * rng.standard_normal()), c.kind,
                                     c.magnitude * max(0.0, 1.0 + sm * rng.standard_normal())))
    return StictionProblem(mass, problem.com, tuple(contacts), problem.gravity)


@dataclass(frozen=True)
class ManifoldSamples:
    """Manifold samples: unit ``directions`` (n, D), raw ``distances`` (n,) N (may be inf), ``cap`` N."""

    directions: FloatArray
    distances: FloatArray
    cap: float

    @property
    def capped(self) -> NDArray[np.bool_]:
        """Samples at or beyond the cap (including every ``inf``)."""
        return ~(self.distances < self.cap)

    @property
    def points(self) -> FloatArray:
        """Finite surface points ``min(d, cap) u`` (n, D) in N."""
        return np.minimum(self.distances, self.cap)[:, None] * self.directions


def sample_manifold(problem: StictionProblem, directions: ArrayLike, rng: np.random.Generator, *,
                    sigma_mass: float = 0.0, sigma_mu: float = 0.0, sigma_angle: float = 0.0,
                    repeats: int = 1, cap: float | None = None, cap_factor: float = 3.0,
                    cone_edges: int = CONE_EDGES) -> ManifoldSamples:
    """Perturbed manifold samples, ``repeats`` independent draws per direction.

    Args:
        cap: distance (N) standing in for ``inf``; default ``cap_factor`` times the median
            finite, non-zero sample (1 N if there is none: then every sample is capped).
            Capping near-tangent directions (d -> inf at the edge of a friction cone) keeps
            the implicit surface well scaled; the minimum is never near the cap.
        Others: see :func:`perturb_problem`.
    """
    rng = _generator(rng)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ConfigError(f"repeats must be an integer >= 1, got {repeats!r}")
    if not math.isfinite(cap_factor) or cap_factor <= 1.0:
        raise ConfigError(f"cap_factor must be finite and > 1, got {cap_factor!r}")
    dirs = np.asarray(directions, dtype=float)
    if dirs.ndim != 2 or dirs.shape[1] != problem.dim or not np.all(np.isfinite(dirs)):
        raise InputError(f"directions must be a finite (n, {problem.dim}) array, got shape {dirs.shape}")
    dirs = np.repeat(dirs / np.linalg.norm(dirs, axis=1, keepdims=True), repeats, axis=0)
    draws = [perturb_problem(problem, rng, sigma_mass, sigma_mu, sigma_angle) for _ in dirs]
    dist = np.array([stiction_distance(p, u, cone_edges) for p, u in zip(draws, dirs)])
    finite = dist[np.isfinite(dist) & (dist > 0.0)]
    if cap is None:
        cap = cap_factor * float(np.median(finite)) if finite.size else 1.0
    elif not math.isfinite(cap) or cap <= 0.0:
        raise ConfigError(f"cap must be finite and > 0 N, got {cap!r}")
    return ManifoldSamples(dirs, dist, float(cap))


@dataclass(frozen=True)
class ExtractionVector:
    """Smallest wrench on the GPIS zero level set.

    Attributes:
        direction: unit direction (D,).
        magnitude: N; ``inf`` when the closest surface point lies at the cap (unbounded).
        vector: ``magnitude * direction`` in N (the cap point when unbounded).
        potential_variance: GP posterior variance of the potential there (dimensionless).
        magnitude_std: delta-method standard deviation of the magnitude (N; inf if flat).
        bounded: False when the closest point is a capped (never moving) direction.
    """

    direction: FloatArray
    magnitude: float
    vector: FloatArray
    potential_variance: float
    magnitude_std: float
    bounded: bool


def _off_surface(x: FloatArray, rays: FloatArray, offset: float) -> tuple[FloatArray, FloatArray]:
    """Off-surface training points and their potentials, for surface samples ``x`` (scaled).

    Outside: one point ``offset`` beyond each sample along its ray, potential +1. Inside:
    the origin and points every ``offset`` down each ray while they stay more than half an
    offset from the origin. Filling the whole segment matters: a far (capped) surface would
    otherwise leave the GP at its prior mean 0 between it and the origin, i.e. a spurious
    zero level set close to the origin. Inside potentials are a truncated signed distance,
    ``-min(1, e / offset)`` with ``e`` the distance to the nearest surface sample, since a
    radial depth overstates the distance where a ray meets the surface obliquely.
    """
    rho = np.linalg.norm(x, axis=1)
    counts = np.floor(rho / offset - 0.5).astype(int)
    inner = [p - offset * np.arange(1, k + 1)[:, None] * u for p, u, k in zip(x, rays, counts) if k >= 1]
    outside = x + offset * rays
    inside = np.vstack(inner + [np.zeros((1, x.shape[1]))])
    tree = cKDTree(x)
    return (np.vstack([outside, inside]),
            np.concatenate([np.ones(len(outside)),
                            -np.minimum(tree.query(inside)[0] / offset, 1.0)]))


class GPIS:
    """A fitted Gaussian Process Implicit Surface in force space (use :meth:`fit`)."""

    def __init__(self, gpr: GaussianProcessRegressor, scale: float, reach: float, cap: float,
                 rays: FloatArray) -> None:
        self.gpr, self.scale, self.reach, self.cap, self.rays = gpr, scale, reach, cap, rays
        self._x = gpr.X_train_
        self._x2 = (self._x * self._x).sum(1)
        self._alpha = gpr.alpha_.ravel()
        kernel = gpr.kernel_
        # Optimised fits carry the noise as a WhiteKernel: C * RBF + White.
        optimised = isinstance(kernel.k2, WhiteKernel)
        self._white = float(kernel.k2.noise_level) if optimised else 0.0
        product = kernel.k1 if optimised else kernel
        self.noise = self._white if optimised else float(gpr.alpha)  # s_n^2 actually used
        self._amp = float(product.k1.constant_value)
        self._ell = float(product.k2.length_scale)

    @classmethod
    def fit(cls, points: ArrayLike, capped: ArrayLike | None = None, *, length_scale: float = 0.5,
            noise: float = 1e-2, offset: float = 0.5, optimize: bool = False) -> "GPIS":
        """Fit to surface points (n, D) in N; ``capped`` flags samples standing in for inf.

        Args:
            length_scale: RBF length in units of the median sample distance (initial value
                when ``optimize``).
            noise: ``s_n^2``, variance of the potential at the samples (initial value when
                ``optimize``). The default 0.01 smooths the scatter of perturbed samples; a
                tiny value makes the GP interpolate that scatter and ring inside the surface.
            offset: distance of the +-1 points from the surface, same units.
            optimize: fit amplitude, length scale and noise (a WhiteKernel) by maximum
                marginal likelihood; slower but steadier on strongly perturbed samples.
        """
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or not np.all(np.isfinite(pts)):
            raise InputError(f"points must be a finite (n, 2 or 3) array, got shape {pts.shape}")
        cap_mask = np.zeros(len(pts), bool) if capped is None else np.asarray(capped, bool)
        if cap_mask.shape != (len(pts),):
            raise InputError(f"capped must have shape ({len(pts)},), got {cap_mask.shape}")
        for name, v in (("length_scale", length_scale), ("noise", noise), ("offset", offset)):
            if not math.isfinite(v) or v <= 0.0:
                raise ConfigError(f"{name} must be finite and > 0, got {v!r}")
        r = np.linalg.norm(pts, axis=1)
        keep = r > 1e-9 * max(float(r.max(initial=0.0)), 1e-300)  # a zero sample has no ray
        pts, r, cap_mask = pts[keep], r[keep], cap_mask[keep]
        if int((~cap_mask).sum()) < pts.shape[1] + 1:
            raise InputError(f"need at least {pts.shape[1] + 1} finite, non-zero manifold samples, "
                             f"got {int((~cap_mask).sum())}")
        scale = float(np.median(r[~cap_mask]))
        x, rays = pts / scale, pts / r[:, None]
        off_x, off_y = _off_surface(x, rays, offset)
        xs, ys = [x, off_x], [np.zeros(len(x)), off_y]
        if optimize:
            kernel = ConstantKernel(1.0, (1e-2, 1e2)) * RBF(length_scale, (1e-2, 1e2)) + WhiteKernel(noise, (1e-8, 1.0))
            gpr = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer="fmin_l_bfgs_b")
        else:
            kernel = ConstantKernel(1.0, "fixed") * RBF(length_scale, "fixed")
            gpr = GaussianProcessRegressor(kernel, alpha=noise, optimizer=None)
        gpr.fit(np.vstack(xs), np.concatenate(ys))
        cap = float(r[cap_mask].min()) if cap_mask.any() else math.inf
        reach = float(np.linalg.norm(x, axis=1).max()) + 2.0 * offset  # rays are searched this far
        return cls(gpr, scale, reach, cap, rays)

    def _scaled(self, x: ArrayLike) -> FloatArray:
        arr = np.atleast_2d(np.asarray(x, dtype=float))
        if arr.shape[1] != self._x.shape[1] or not np.all(np.isfinite(arr)):
            raise InputError(f"query points must be finite with {self._x.shape[1]} columns, got shape {arr.shape}")
        return arr / self.scale

    def _k(self, xn: FloatArray) -> FloatArray:
        # |a - b|^2 = |a|^2 + |b|^2 - 2 a.b: one matrix product instead of an (m, n, D) array.
        d2 = (xn * xn).sum(1)[:, None] + self._x2[None, :] - 2.0 * xn @ self._x.T
        return self._amp * np.exp(-0.5 * np.maximum(d2, 0.0) / self._ell**2)

    def mean(self, x: ArrayLike) -> FloatArray:
        """Posterior mean potential at points (m, D) in N: < 0 inside, 0 on, > 0 outside."""
        return self._k(self._scaled(x)) @ self._alpha

    def variance(self, x: ArrayLike) -> FloatArray:
        """Posterior variance of the latent potential (dimensionless, >= 0), without the noise."""
        _, std = self.gpr.predict(self._scaled(x), return_std=True)
        return np.maximum(std**2 - self._white, 0.0)

    def gradient(self, x: ArrayLike) -> FloatArray:
        """Gradient of the mean with respect to the force (1/N): analytic for the RBF kernel."""
        xn = self._scaled(x)
        w = self._k(xn) * self._alpha  # d/dx k(x, x_i) = -k(x, x_i) (x - x_i) / l^2
        return -(xn * w.sum(1)[:, None] - w @ self._x) / self._ell**2 / self.scale

    def normal(self, x: ArrayLike) -> FloatArray:
        """Unit outward surface normals (m, D), the normalised gradient (zero where flat)."""
        g = self.gradient(x)
        n = np.linalg.norm(g, axis=1, keepdims=True)
        return np.divide(g, n, out=np.zeros_like(g), where=n > 1e-300)

    def _first_crossings(self, rays: FloatArray, steps: int = 128) -> tuple[FloatArray, NDArray[np.intp], FloatArray]:
        """Grid ``t`` (N), index of the first - to + step along each ray (-1: none), and the
        linearly interpolated crossing (N, inf: none)."""
        # Quadratic spacing: fine near the origin, where the extraction vector lies, coarse
        # out towards the cap (which can be far beyond the typical sample distance).
        t = np.linspace(0.0, 1.0, steps) ** 2 * self.reach * self.scale
        first = np.full(len(rays), -1)
        estimate = np.full(len(rays), math.inf)
        for lo in range(0, len(rays), 32):  # chunks keep the kernel matrix small
            chunk = rays[lo : lo + 32]
            m = self.mean((t[None, :, None] * chunk[:, None, :]).reshape(-1, chunk.shape[1])).reshape(len(chunk), steps)
            up = (m[:, :-1] < 0.0) & (m[:, 1:] >= 0.0)
            idx = np.where(up.any(axis=1), up.argmax(axis=1), -1)
            first[lo : lo + 32] = idx
            for j in np.nonzero(idx >= 0)[0]:
                i = idx[j]
                estimate[lo + j] = t[i] + (t[i + 1] - t[i]) * m[j, i] / (m[j, i] - m[j, i + 1])
        return t, first, estimate

    def ray_root(self, direction: ArrayLike) -> float:
        """Distance (N) of the first - to + crossing of the mean along a ray; inf if none."""
        u = np.asarray(direction, dtype=float)
        if u.shape != (self._x.shape[1],) or not np.all(np.isfinite(u)) or np.linalg.norm(u) < 1e-12:
            raise InputError(f"direction must be a finite non-zero {self._x.shape[1]}-vector, got {direction!r}")
        u = u / np.linalg.norm(u)
        t, first, _ = self._first_crossings(u[None, :])
        if first[0] < 0:
            return math.inf
        i = int(first[0])
        f = lambda s: float(self.mean(s * u)[0])  # noqa: E731 - scalar view for brentq
        return float(brentq(f, t[i], t[i + 1], xtol=1e-10 * self.scale))

    def extraction_vector(self, directions: ArrayLike | None = None, refine: bool = True) -> ExtractionVector:
        """Closest zero-level point to the origin, searched along ``directions`` (default: sample rays)."""
        rays = self.rays if directions is None else np.asarray(directions, dtype=float)
        norms = np.linalg.norm(rays, axis=1, keepdims=True) if rays.ndim == 2 else np.zeros((1, 1))
        if rays.shape[1:] != (self._x.shape[1],) or not np.all(np.isfinite(norms)) or np.any(norms < 1e-12):
            raise InputError(f"directions must be finite non-zero rows of length {self._x.shape[1]}")
        rays = rays / norms
        _, first, coarse = self._first_crossings(rays)
        if not (first >= 0).any():
            raise InputError("the implicit surface does not cross any searched ray")
        # Root-find exactly only on the few rays whose interpolated crossing comes first.
        candidates = [int(i) for i in np.argsort(coarse)[:8] if math.isfinite(coarse[i])]
        roots = [self.ray_root(rays[i]) for i in candidates]
        best = rays[candidates[int(np.argmin(roots))]]
        if refine:
            best = self._refine(best, float(min(roots)))
        d = self.ray_root(best)
        point = d * best
        var = float(self.variance(point)[0])
        slope = float(self.gradient(point)[0] @ best)
        std = math.sqrt(var) / slope if slope > 1e-300 else math.inf
        bounded = d < 0.999 * self.cap
        return ExtractionVector(best, d if bounded else math.inf, point, var, std, bounded)

    def _refine(self, start: FloatArray, root: float) -> FloatArray:
        def cost(v: FloatArray) -> float:
            return min(self.ray_root(v), 1e6 * self.scale) if np.linalg.norm(v) > 1e-9 else 1e6 * self.scale

        if start.shape[0] == 2:
            a0 = math.atan2(start[1], start[0])
            res = minimize_scalar(lambda a: cost(np.array([math.cos(a), math.sin(a)])),
                                  bounds=(a0 - 0.2, a0 + 0.2), method="bounded", options={"xatol": 1e-6})
            cand = np.array([math.cos(res.x), math.sin(res.x)])
        else:
            simplex = start + 0.1 * np.vstack([np.zeros(3), np.eye(3)])
            res = minimize(cost, start, method="Nelder-Mead",
                           options={"initial_simplex": simplex, "xatol": 1e-6, "fatol": 1e-9 * root})
            cand = res.x / np.linalg.norm(res.x)
        return cand if self.ray_root(cand) <= root else start
