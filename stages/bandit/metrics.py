"""Disappointment and the figures summarised from it (thesis eq. 3.4, SPEC C).

Disappointment after step ``t`` is ``D(t) = sum_{s <= t} [Delta(s) - lambda 1{a(s) = P}]``
in the study's cost unit (lower is better; negative is operator satisfaction). Arrays
are step-major: ``(T, R)`` for ``T`` steps of ``R`` runs.

Definitions chosen here (the thesis shows curves, not numbers):

- confidence band: mean over runs +- ``z * sd / sqrt(R)`` (normal approximation of the
  mean's interval at the requested level);
- slope: ``(D(T-1) - D(T-1-w)) / w`` per run over the final ``w`` steps (cost unit per
  step), summarised like the final value;
- adaptation time: steps from the change until the policy has recovered a share of what
  is recoverable. With the expected increments ``stick(t)`` of keeping the action that
  was optimal just before the change and ``oracle(t)`` of the best action at ``t``, it
  is the first ``t >= change + window - 1`` with ``stick - oracle >= min_gap`` at which
  the policy's mean increment, averaged over the trailing ``window`` steps, is at most
  the same average of ``stick - share * (stick - oracle)`` (so it is at least
  ``window - 1``). It needs no policy internals, and PIU's optimism (it keeps re-trying
  ``P``, recovering part of the gap when ``P`` slips) does not stop it from counting as
  adapted. The window and ``min_gap`` keep run-average noise and UCB1's
  synchronised exploration bursts from passing for adaptation.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from scipy.stats import norm

from stages.bandit.environments import MobilityEnvironment
from stages.bandit.params import BanditParams
from stages.bandit.policies import Rollout


def increments(deviations: np.ndarray, actions: np.ndarray, preferred: int,
               preference_lambda: float) -> np.ndarray:
    """Per-step disappointment ``Delta(t) - lambda 1{a(t) = P}`` (cost unit), same shape."""
    return deviations - preference_lambda * (actions == preferred)


def disappointment(deviations: np.ndarray, actions: np.ndarray, preferred: int,
                   preference_lambda: float) -> np.ndarray:
    """Cumulative disappointment ``D(t)`` along axis 0 (cost unit)."""
    return np.cumsum(increments(deviations, actions, preferred, preference_lambda), axis=0)


def mean_band(values: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over the last axis (runs) and its two-sided ``confidence`` interval.

    One run gives a zero-width interval (there is no spread to estimate).
    """
    n = values.shape[-1]
    mean = values.mean(axis=-1)
    if n < 2:
        return mean, mean.copy(), mean.copy()
    half = norm.ppf(0.5 + confidence / 2.0) * values.std(axis=-1, ddof=1) / np.sqrt(n)
    return mean, mean - half, mean + half


def final_slopes(cumulative: np.ndarray, window: int) -> np.ndarray:
    """Per-run slope of ``D`` over the final ``window`` steps (cost unit per step)."""
    end = cumulative[-1]
    start = cumulative[-1 - window] if window < len(cumulative) else np.zeros_like(end)
    return (end - start) / window


def expected_rates(mean_deviation: np.ndarray, preferred: int, preference_lambda: float) -> np.ndarray:
    """Expected increment of each action, ``mu_i(t) - lambda 1{i = P}``, shape ``(..., A)``."""
    bias = np.zeros(mean_deviation.shape[-1])
    bias[preferred] = preference_lambda
    return mean_deviation - bias


def oracle_actions(rates: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """The OMAB-optimal action per leading index: least expected increment, then nominal cost."""
    order = np.lexsort((np.broadcast_to(nominal, rates.shape), rates), axis=-1)
    return order[..., 0]


def adaptation_step(rate: np.ndarray, action_rates: np.ndarray, nominal: np.ndarray, change: int,
                    share: float, min_gap: float, window: int) -> int | None:
    """Steps from ``change`` until the policy adapts (see module docstring), or None if never.

    Args:
        rate: ``(T,)`` the policy's mean increment per step (cost unit).
        action_rates: ``(T, A)`` expected increment of every action per step.
        nominal: ``(A,)`` nominal costs (tie-break of the optimal action).
        change: first step of the change.
        share: share of the gap to recover, in (0, 1).
        min_gap: smallest ``stick - oracle`` (cost unit) that counts as a change.
        window: steps of the trailing mean of ``rate``.
    """
    old = int(oracle_actions(action_rates[change - 1], nominal))
    stick, oracle = action_rates[:, old], action_rates.min(axis=1)
    gap = stick - oracle
    threshold = stick - share * gap

    def trailing(x: np.ndarray) -> np.ndarray:
        return np.convolve(x, np.ones(window) / window)[: len(x)]

    hit = (gap >= min_gap) & (trailing(rate) <= trailing(threshold))
    hit[: change + window - 1] = False  # only windows wholly after the change
    found = np.flatnonzero(hit)
    return int(found[0] - change) if found.size else None


def modal_sequence(actions: np.ndarray, length: int) -> tuple[tuple[int, ...], float]:
    """The most common first ``length`` actions over runs (columns) and its share of runs."""
    counts = Counter(map(tuple, actions[:length].T.tolist()))
    sequence, count = counts.most_common(1)[0]
    return tuple(int(a) for a in sequence), count / actions.shape[1]


def sequence_share(actions: np.ndarray, sequence: tuple[int, ...]) -> float:
    """Share of runs (columns) whose first actions are ``sequence``."""
    head = actions[: len(sequence)]
    return float(np.mean(np.all(head == np.asarray(sequence)[:, None], axis=0)))


def mobility_figures(env: MobilityEnvironment, rollouts: dict[str, Rollout],
                     params: BanditParams) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Per-step curves and per-(scenario, policy) summary rows of the mobility study.

    Args:
        env: the environment that was run.
        rollouts: policy name -> its rollout on ``env``.
        params: the stage's parameters.

    Returns:
        Columns of the trace (one row per scenario, policy and step; kJ/m) and the
        summary rows (see :mod:`schemas.bandit`).
    """
    m, runs, steps = params.mobility, env.runs, env.steps
    action_rates = expected_rates(env.mean_deviation[:steps], env.preferred, m.preference_lambda)  # (T, S, A)
    optimal = oracle_actions(action_rates, env.nominal)  # (T, S)
    columns: dict[str, list[np.ndarray]] = {k: [] for k in (
        "scenario", "policy", "step", "disappointment_mean", "disappointment_lo", "disappointment_hi",
        "increment_mean", "preferred_share", "optimal_share")}
    rows = []
    for s, scenario in enumerate(env.scenarios):
        block = slice(s * runs, (s + 1) * runs)
        change = None if scenario.startswith("stationary") else m.change_step
        for name, result in rollouts.items():
            acts, inc = result.actions[:, block], increments(result.deviations[:, block], result.actions[:, block],
                                                             env.preferred, m.preference_lambda)
            cumulative = np.cumsum(inc, axis=0)
            mean, lo, hi = mean_band(cumulative, params.confidence)
            rate = inc.mean(axis=1)
            on_optimal = (acts == optimal[:, s : s + 1]).mean(axis=1)
            on_preferred = (acts == env.preferred).mean(axis=1)
            for key, value in (("scenario", np.full(steps, scenario)), ("policy", np.full(steps, name)),
                               ("step", np.arange(steps)), ("disappointment_mean", mean), ("disappointment_lo", lo),
                               ("disappointment_hi", hi), ("increment_mean", rate), ("preferred_share", on_preferred),
                               ("optimal_share", on_optimal)):
                columns[key].append(value)
            slope = mean_band(final_slopes(cumulative, m.slope_window), params.confidence)
            adapted = None if change is None else adaptation_step(
                rate, action_rates[:, s], env.nominal, change, m.adaptation_share, m.adaptation_min_gap,
                m.adaptation_window)
            tail = slice(steps - m.slope_window, steps)
            rows.append({
                "scenario": scenario, "policy": name, "runs": runs,
                "final_disappointment_mean": float(mean[-1]), "final_disappointment_lo": float(lo[-1]),
                "final_disappointment_hi": float(hi[-1]),
                "slope_mean": float(slope[0]), "slope_lo": float(slope[1]), "slope_hi": float(slope[2]),
                "slope_window": m.slope_window, "change_step": change, "adaptation_steps": adapted,
                "preferred_share_final": float(on_preferred[tail].mean()),
                "optimal_share_final": float(on_optimal[tail].mean()),
            })
    return {k: np.concatenate(v) for k, v in columns.items()}, rows


def crust_before(actions: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """``(T, R)`` whether the crust was intact before each step (no breaker played yet)."""
    broken = np.cumsum(breaks[actions], axis=0) > 0
    return np.vstack([np.ones((1, actions.shape[1]), dtype=bool), ~broken[:-1]])
