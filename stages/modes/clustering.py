"""DBSCAN mode discovery with a scored parameter sweep (SPEC A4).

The thesis kept "the highest scoring cluster set" without saying which score. Ours:

    score = silhouette(non-noise points) - noise_penalty * noise_share

computed on standardised features. The silhouette (scikit-learn, on a seeded sample of
at most ``silhouette_sample`` points) rewards modes that are compact and far apart; the
penalty stops the sweep from buying separation by declaring hard points noise. A
clustering with a single mode scores its silhouette as 0 (nothing to separate), and one
that leaves more than ``max_noise_share`` of the failures as noise is infeasible.

The eps candidates come from the k-distance curve (the distance of every point to its
``min_samples``-th nearest neighbour, sorted): its quantiles ``eps_quantiles`` for each
``min_samples``. The curve is returned for plotting.

Speed: the sweep asks one ball-tree radius query, at its largest eps, and runs each DBSCAN
on the pairs within that setting's eps, with scikit-learn's own core loop. Nine separate
DBSCAN fits spend almost all their time in their own radius queries
(``benchmarks/modes_speed.py``; docs/performance.md).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.cluster._dbscan_inner import dbscan_inner
from sklearn.metrics import silhouette_score
from sklearn.neighbors import NearestNeighbors


@dataclass(frozen=True)
class Clustering:
    """One DBSCAN run of the sweep: labels are DBSCAN's (-1 = noise), never shown to users."""

    eps: float
    min_samples: int
    eps_quantile: float
    labels: np.ndarray
    n_clusters: int
    noise_share: float
    silhouette: float
    score: float
    feasible: bool

    def record(self) -> dict:
        """The sweep row written to modes.json and the sweep plot."""
        return {
            "eps": round(self.eps, 6), "min_samples": self.min_samples, "eps_quantile": self.eps_quantile,
            "n_clusters": self.n_clusters, "noise_share": round(self.noise_share, 6),
            "silhouette": round(self.silhouette, 6), "score": round(self.score, 6), "feasible": self.feasible,
        }


def k_distance_curves(x: np.ndarray, ks: Sequence[int]) -> dict[int, np.ndarray]:
    """For each k, the sorted distances of every point to its k-th neighbour (itself counted first,
    as DBSCAN counts a point in its own neighbourhood)."""
    k_max = min(max(ks), len(x))
    distances, _ = NearestNeighbors(n_neighbors=k_max, n_jobs=-1).fit(x).kneighbors(x)
    return {k: np.sort(distances[:, min(k, k_max) - 1]) for k in ks}


@dataclass(frozen=True)
class RadiusNeighbours:
    """Every point's neighbours within a radius, itself included, as flat pairs.

    Pairs keep the order of the ball tree's radius query, so the pairs within a smaller
    eps are, row by row, what a query at that eps returns (DBSCAN gives a border point to
    the first cluster that reaches it, so the order matters).
    """

    n_points: int
    rows: np.ndarray  # the query point of each pair
    neighbours: np.ndarray  # its neighbour
    distances: np.ndarray  # their distance, in the units of x

    @classmethod
    def within(cls, x: np.ndarray, radius: float) -> RadiusNeighbours:
        # ball_tree answers the dense radius queries of these low-dimensional features faster
        # than kd_tree (docs/performance.md, "Measured choices").
        distances, neighbours = NearestNeighbors(radius=radius, algorithm="ball_tree", n_jobs=-1).fit(x).radius_neighbors(x)
        counts = np.fromiter((len(n) for n in neighbours), dtype=np.intp, count=len(x))
        return cls(len(x), np.repeat(np.arange(len(x)), counts), np.concatenate(neighbours), np.concatenate(distances))

    def dbscan(self, eps: float, min_samples: int) -> np.ndarray:
        """DBSCAN labels (-1 = noise) at ``eps`` (at most the radius), as ``sklearn.cluster.DBSCAN``
        computes them from its own neighbourhoods: a point is core when at least
        ``min_samples`` points, itself included, lie within ``eps``."""
        kept = self.distances <= eps
        counts = np.bincount(self.rows[kept], minlength=self.n_points)
        neighbourhoods = np.empty(self.n_points, dtype=object)
        neighbourhoods[:] = np.split(self.neighbours[kept], np.cumsum(counts)[:-1])
        labels = np.full(self.n_points, -1, dtype=np.intp)
        dbscan_inner(np.asarray(counts >= min_samples, dtype=np.uint8), neighbourhoods, labels)
        return labels


def score_labels(x: np.ndarray, labels: np.ndarray, noise_penalty: float, sample: int, seed: int) -> tuple[float, float]:
    """(silhouette of the non-noise points, score) of one labelling."""
    kept = labels >= 0
    noise_share = 1.0 - kept.mean() if len(labels) else 1.0
    n_clusters = len(np.unique(labels[kept]))
    silhouette = 0.0
    if n_clusters >= 2:
        silhouette = float(
            silhouette_score(x[kept], labels[kept], sample_size=min(sample, int(kept.sum())), random_state=seed)
        )
    return silhouette, silhouette - noise_penalty * noise_share


def sweep(
    x: np.ndarray,
    min_samples: Sequence[int],
    eps_quantiles: Sequence[float],
    max_noise_share: float,
    noise_penalty: float,
    silhouette_sample: int,
    seed: int,
    on_step: Callable[[], None] | None = None,
) -> tuple[list[Clustering], dict[int, np.ndarray]]:
    """Run DBSCAN for every (min_samples, eps quantile) pair on standardised ``x``."""
    curves = k_distance_curves(x, min_samples)
    settings = [(k, q, float(max(np.quantile(curves[k], q), 1e-9))) for k in min_samples for q in eps_quantiles]
    pairs = RadiusNeighbours.within(x, max(eps for _, _, eps in settings))
    results = []
    for k, q, eps in settings:
        labels = pairs.dbscan(eps, k)
        n_clusters = len(np.unique(labels[labels >= 0]))
        noise_share = float((labels < 0).mean())
        silhouette, score = score_labels(x, labels, noise_penalty, silhouette_sample, seed)
        results.append(Clustering(eps, k, q, labels, n_clusters, noise_share, silhouette, score,
                                  n_clusters >= 1 and noise_share <= max_noise_share))
        if on_step:
            on_step()
    return results, curves


def best(results: Sequence[Clustering]) -> Clustering | None:
    """The feasible clustering with the highest score (the earliest in sweep order on ties)."""
    feasible = [r for r in results if r.feasible]
    return max(feasible, key=lambda r: r.score) if feasible else None
