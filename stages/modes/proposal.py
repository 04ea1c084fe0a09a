"""Where each mode arises over a task's drawn values, and the proposal ``enrich`` draws from.

The nominal distribution ``p`` is the task's own sampler. A round of ``enrich`` keeps a
candidate episode ``x ~ p`` with probability ``a(x)`` (rejection sampling), so the extra
episodes follow ``q(x) = p(x) a(x) / Z`` with ``Z = E_p[a]``, and an extra episode's
importance weight is ``p(x) / q(x) = Z / a(x)``. ``Z`` is the mean of ``a`` over every
candidate the round screened. ``a`` never falls below a floor, so ``q`` covers all of
``p``'s support and the weights stay bounded (by ``Z / floor``): the nominal mode shares can
be read back from the extra episodes alone (:func:`weighted_share`).

``a(x)`` comes from a classifier of the mode over the drawn values of a placement (scikit-
learn's histogram gradient boosting, fitted on every judged placement so far): a
candidate's score is the largest, over its placements, of ``sum_m w_m P(m | x)``, with
``w_m`` the share of mode ``m``'s minimum still missing over its nominal share
(:func:`mode_weights`); ``a`` is the score over a reference score (a high quantile of a
pilot block's scores, screened and then skipped, so ``a`` is one fixed function within the
round), clipped to ``[floor, 1]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.neighbors import NearestNeighbors

from pipeline.runner import episode_rng
from schemas.modes import NOISE, SUCCESS
from stages.models.metrics import wilson


def drawn_values(task, task_params, seed: int, stream: str, episode: int) -> dict[int, dict[str, float]]:
    """What the task's sampler draws first for episode ``episode`` of ``stream``, per judged object."""
    return task.drawn_placements(task_params, episode_rng(seed, stream, episode))


def as_matrix(rows: Sequence[Mapping[str, float]], columns: Sequence[str]) -> np.ndarray:
    """The drawn values of placements as an (n, len(columns)) float matrix, in ``columns`` order."""
    return np.array([[float(row[c]) for c in columns] for row in rows], dtype=float).reshape(len(rows), len(columns))


class ModeModel:
    """P(mode | drawn values) of one placement: a histogram gradient boosting classifier.

    Deterministic for given data and ``seed`` (no early stopping, so no random split).
    """

    def __init__(self, seed: int):
        self.seed = seed
        self.classes: list[str] = []
        self._model: HistGradientBoostingClassifier | None = None

    def fit(self, x: np.ndarray, modes: Sequence[str]) -> ModeModel:
        labels = np.asarray(modes, dtype=object)
        self.classes = sorted(set(labels.tolist()))
        if len(self.classes) > 1:
            self._model = HistGradientBoostingClassifier(max_iter=200, learning_rate=0.1, early_stopping=False,
                                                         random_state=self.seed)
            self._model.fit(x, np.array([self.classes.index(m) for m in labels]))
        return self

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        """(n, len(classes)) probabilities, columns in :attr:`classes` order."""
        if self._model is None:
            return np.ones((len(x), len(self.classes)))
        out = np.zeros((len(x), len(self.classes)))
        out[:, self._model.classes_] = self._model.predict_proba(x)
        return out


def mode_weights(missing: Mapping[str, float], needed: Mapping[str, float], nominal_share: Mapping[str, float]) -> dict[str, float]:
    """``w_m``: the share of mode ``m``'s need still missing over its nominal share (0 once met)."""
    return {m: (missing[m] / needed[m]) / max(nominal_share.get(m, 0.0), 1e-4)
            for m in missing if missing[m] > 0 and needed[m] > 0}


def scores(model: ModeModel, x: np.ndarray, owner: np.ndarray, n_candidates: int, weights: Mapping[str, float]) -> np.ndarray:
    """Each candidate's score: the largest ``sum_m w_m P(m | x)`` over its placements.

    ``x`` holds the placements' drawn values, ``owner`` the candidate (0..n_candidates-1) of each.
    """
    w = np.array([weights.get(c, 0.0) for c in model.classes])
    per_placement = model.probabilities(x) @ w if len(x) else np.zeros(0)
    out = np.zeros(n_candidates)
    np.maximum.at(out, owner, per_placement)
    return out


def acceptance(score: np.ndarray, reference: float, floor: float) -> np.ndarray:
    """``a(x) = clip(score / reference, floor, 1)``; ``floor`` everywhere when no mode is favoured."""
    if not reference > 0:
        return np.full(len(score), floor)
    return np.clip(score / reference, floor, 1.0)


def assign_modes(z_nominal: np.ndarray, nominal_modes: Sequence[str], eps: float, z_new: np.ndarray) -> list[str]:
    """The mode of new failures (standardised as the catalogue standardised the nominal ones):
    that of the nearest nominal failure in a mode when it lies within DBSCAN's ``eps``, else
    ``noise``. Nominal noise points are not neighbours (they belong to no mode)."""
    labels = np.asarray(nominal_modes, dtype=object)
    clustered = labels != NOISE
    if len(z_new) == 0:
        return []
    if not clustered.any():
        return [NOISE] * len(z_new)
    finder = NearestNeighbors(n_neighbors=1).fit(z_nominal[clustered])
    distance, index = finder.kneighbors(z_new)
    members = labels[clustered]
    return [str(members[i]) if d <= eps else NOISE for d, i in zip(distance[:, 0], index[:, 0])]


def weighted_share(modes: Sequence[str], weights: np.ndarray, mode: str) -> tuple[float, tuple[float, float], float]:
    """Self-normalised importance estimate of ``mode``'s nominal share from weighted placements:
    (share, 95 % Wilson interval over the effective sample size, that size ``(sum w)^2 / sum w^2``)."""
    w = np.asarray(weights, dtype=float)
    if w.size == 0 or w.sum() <= 0:
        return float("nan"), (0.0, 1.0), 0.0
    inside = np.asarray(modes, dtype=object) == mode
    share = float(w[inside].sum() / w.sum())
    n_eff = float(w.sum() ** 2 / (w**2).sum())
    return share, wilson(share * n_eff, n_eff), n_eff


def needed_modes(modes: Sequence[str]) -> list[str]:
    """The modes a minimum applies to: ``success`` and every failure mode (noise is not a mode)."""
    unique = set(modes) - {NOISE}
    return [m for m in (SUCCESS,) if m in unique] + sorted(unique - {SUCCESS})
