"""The four OMAB policies of thesis ch. 3, vectorised over a batch of runs, and a rollout.

Notation (SPEC C): actions ``i``, nominal costs ``c_bar_i``, preferred action ``P``,
preference ``lambda`` (cost unit), deviation ``Delta(t) = c(t) - c_bar_{a(t)}``. Every
policy keeps action values ``Q`` for ``B`` runs, starts from ``Q_i(0) = -lambda 1{i = P}``
without initial plays, and exploits by playing the cheapest-nominal action among the
minimisers of its index (the active set ``I(t)``). Arrays are action-major, ``(A, B)``:
reductions over the few actions are then a handful of fast vector operations (a
reduction along a short contiguous axis is much slower in numpy).

- ``epsilon_greedy`` (eqs. 3.10-3.12): ``Q_i`` = mean ``Delta`` over plays of ``i``
  minus ``lambda 1{i = P}``; with probability ``epsilon`` a uniformly random action.
- ``ucb1`` (eq. 3.17): argmin of ``Q_i - sqrt(2 ln t / N_i)``. Our choices where the
  thesis is silent: ``ln t`` uses ``max(t, 1)`` (``t`` = steps taken), and an unplayed
  action counts ``N_i = 1`` in the bonus, so no initial plays are needed (the a-priori
  value stands in for the first sample) and the first action is ``P``.
- ``piu`` (eqs. 3.20-3.23): every value updated every step,
  ``Q_i += alpha (q_i - Q_i)`` with ``q_i = Delta 1{a = i} - lambda 1{i = P}``.
- ``piu_ed`` (eqs. 3.24-3.25): PIU with rate ``alpha`` when the scaled signal change
  ``phi_Delta <= psi`` and ``alpha * phi_Delta`` otherwise, capped at 1 so a value never
  overshoots its target. (As written in the thesis, a change just above ``psi`` but
  below 1 slows the update; we keep the formula as published.)
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from stages.bandit.environments import CostEnvironment, Draws, require_generator, stream

_TIE = 1e-12  # cost units: values this close count as equal (untouched values are exact zeros)


@dataclass
class PolicyState:
    """Per-run learning state: values ``(A, B)``, and sample sums and counts where used."""

    values: np.ndarray
    sums: np.ndarray
    plays: np.ndarray


class Policy(ABC):
    """An OMAB policy over actions with ``nominal`` costs and preferred index ``preferred``.

    Args:
        nominal: ``(A,)`` nominal costs (cost unit).
        preferred: index of ``P``.
        preference_lambda: ``lambda`` (cost unit), > 0.
    """

    name: ClassVar[str]
    uses_uniforms: ClassVar[bool] = False
    uses_signal: ClassVar[bool] = False

    def __init__(self, nominal: np.ndarray, preferred: int, preference_lambda: float) -> None:
        self.nominal = np.asarray(nominal, dtype=float)
        self.bias = np.zeros(len(self.nominal))
        self.bias[preferred] = preference_lambda  # lambda 1{i = P}
        self.preferred = preferred
        # Actions from the dearest nominal to the cheapest: the last minimiser written wins.
        self._dearest_first = [int(i) for i in np.argsort(self.nominal, kind="stable")[::-1]]

    def start(self, batch: int) -> PolicyState:
        """A fresh state for ``batch`` runs: ``Q_i(0) = -lambda 1{i = P}``."""
        values = np.repeat(-self.bias[:, None], batch, axis=1)
        return PolicyState(values, np.zeros_like(values), np.zeros_like(values))

    def exploit(self, index: np.ndarray) -> np.ndarray:
        """Per run (column), the cheapest-nominal action among the minimisers of ``index``."""
        low = index.min(axis=0) + _TIE
        first, *rest = self._dearest_first
        choice = np.full(index.shape[1], first, dtype=np.intp)
        for i in rest:
            choice = np.where(index[i] <= low, i, choice)
        return choice

    @abstractmethod
    def choose(self, state: PolicyState, t: int, uniforms: np.ndarray | None) -> np.ndarray:
        """Actions ``(B,)`` for step ``t`` (``uniforms``: ``(B,)`` U[0, 1) draws or None)."""

    @abstractmethod
    def update(self, state: PolicyState, actions: np.ndarray, deviation: np.ndarray,
               signal_change: np.ndarray | None) -> np.ndarray | None:
        """Learn from ``deviation`` ``(B,)`` of ``actions``; returns the rates used, if any."""


class _SampleMean(Policy):
    """Shared update of the sample-mean policies (eq. 3.10)."""

    def update(self, state: PolicyState, actions: np.ndarray, deviation: np.ndarray,
               signal_change: np.ndarray | None) -> None:
        flat = actions * len(actions) + np.arange(len(actions))  # index into the (A, B) arrays
        sums, plays = state.sums.reshape(-1), state.plays.reshape(-1)
        sums[flat] += deviation
        plays[flat] += 1.0
        state.values.reshape(-1)[flat] = sums[flat] / plays[flat] - self.bias.take(actions)
        return None


class EpsilonGreedy(_SampleMean):
    """epsilon-greedy OMAB (eq. 3.12); ``epsilon`` in [0, 1]."""

    name = "epsilon_greedy"
    uses_uniforms = True

    def __init__(self, nominal: np.ndarray, preferred: int, preference_lambda: float, epsilon: float) -> None:
        super().__init__(nominal, preferred, preference_lambda)
        self.epsilon = epsilon

    def choose(self, state: PolicyState, t: int, uniforms: np.ndarray | None) -> np.ndarray:
        greedy = self.exploit(state.values)
        if self.epsilon == 0.0:
            return greedy
        # One draw decides both: u < epsilon explores, and u / epsilon is then U[0, 1).
        explore = uniforms < self.epsilon
        n = len(self.nominal)
        random = np.minimum((uniforms / self.epsilon * n).astype(np.intp), n - 1)
        return np.where(explore, random, greedy)


class UCB1(_SampleMean):
    """UCB1 OMAB (eq. 3.17)."""

    name = "ucb1"

    def choose(self, state: PolicyState, t: int, uniforms: np.ndarray | None) -> np.ndarray:
        bonus = np.sqrt(2.0 * np.log(max(t, 1)) / np.maximum(state.plays, 1.0))
        return self.exploit(state.values - bonus)


class PIU(Policy):
    """Preferential Incremental Update (eqs. 3.20-3.23); ``alpha`` in (0, 1)."""

    name = "piu"

    def __init__(self, nominal: np.ndarray, preferred: int, preference_lambda: float, alpha: float) -> None:
        super().__init__(nominal, preferred, preference_lambda)
        self.alpha = alpha

    def choose(self, state: PolicyState, t: int, uniforms: np.ndarray | None) -> np.ndarray:
        return self.exploit(state.values)

    def rate(self, signal_change: np.ndarray | None, batch: int) -> np.ndarray | float:
        """The update rate: ``alpha`` for PIU."""
        return self.alpha

    def update(self, state: PolicyState, actions: np.ndarray, deviation: np.ndarray,
               signal_change: np.ndarray | None) -> np.ndarray:
        rate = self.rate(signal_change, len(actions))
        # Q += rate (q - Q) with q = -lambda 1{i=P} + Delta 1{i=a}, done in place.
        state.values *= 1.0 - rate
        state.values[self.preferred] -= rate * self.bias[self.preferred]
        state.values.reshape(-1)[actions * len(actions) + np.arange(len(actions))] += rate * deviation
        return np.broadcast_to(rate, actions.shape)


class PIUED(PIU):
    """PIU with exteroceptively informed decay (eqs. 3.24-3.25).

    Args:
        psi: deadband on ``phi_Delta`` (dimensionless).
        signal_scale: ``phi_Delta = signal_scale * ||phi(t+1) - phi(t)||`` (per RGB unit).
    """

    name = "piu_ed"
    uses_signal = True

    def __init__(self, nominal: np.ndarray, preferred: int, preference_lambda: float, alpha: float, psi: float,
                 signal_scale: float) -> None:
        super().__init__(nominal, preferred, preference_lambda, alpha)
        self.psi, self.signal_scale = psi, signal_scale

    def rate(self, signal_change: np.ndarray | None, batch: int) -> np.ndarray:
        """``alpha^phi`` per run: ``alpha``, or ``min(alpha * phi_Delta, 1)`` above the deadband."""
        if signal_change is None:
            return np.full(batch, self.alpha)
        phi = self.signal_scale * signal_change
        return np.where(phi > self.psi, np.minimum(self.alpha * phi, 1.0), self.alpha)


POLICY_NAMES = (EpsilonGreedy.name, UCB1.name, PIU.name, PIUED.name)


def make_policies(nominal: np.ndarray, preferred: int, preference_lambda: float, epsilon: float,
                  alpha: float, psi: float, signal_scale: float) -> list[Policy]:
    """The four policies in :data:`POLICY_NAMES` order."""
    return [EpsilonGreedy(nominal, preferred, preference_lambda, epsilon),
            UCB1(nominal, preferred, preference_lambda),
            PIU(nominal, preferred, preference_lambda, alpha),
            PIUED(nominal, preferred, preference_lambda, alpha, psi, signal_scale)]


@dataclass(frozen=True)
class Rollout:
    """What a batch did: actions and deviations ``(T, B)``; optionally rates and values.

    ``values[t]`` are the action values after learning from step ``t`` (``(T, A, B)``).
    """

    actions: np.ndarray
    deviations: np.ndarray
    rates: np.ndarray | None = None
    values: np.ndarray | None = None
    signal_change: np.ndarray | None = None


def rollout(policy: Policy, env: CostEnvironment, draws: Draws, rng: np.random.Generator,
            record: bool = False) -> Rollout:
    """Run ``policy`` on every run of ``env`` for ``env.steps`` steps.

    Args:
        policy: the policy (its own randomness comes from ``rng``).
        env: the environment; ``draws`` its random inputs (shared between policies).
        rng: Generator for the policy's own draws (epsilon-greedy's exploration).
        record: keep rates, values and signal changes too (small batches only).
    """
    require_generator(rng)
    steps, batch = env.steps, env.batch
    uniforms = None
    if policy.uses_uniforms:  # run-major, like the environment's draws
        uniforms = np.ascontiguousarray(rng.random((batch, steps)).T)
    actions = np.empty((steps, batch), dtype=np.int16)
    deviations = np.empty((steps, batch))
    keep = {k: [] for k in ("rates", "values", "signal_change")} if record else None
    state, pstate = env.start(draws), policy.start(batch)
    watch = policy.uses_signal or record
    previous = env.signal(state, 0, draws) if watch else None
    for t in range(steps):
        a = policy.choose(pstate, t, None if uniforms is None else uniforms[t])
        deviation = env.cost(state, t, a, draws) - policy.nominal.take(a)
        change = None
        if previous is not None:
            # The signal after acting is the one seen when choosing step t + 1.
            current = env.signal(state, t + 1, draws)
            change = np.sqrt(np.square(current - previous).sum(axis=0))
            previous = current
        rates = policy.update(pstate, a, deviation, change)
        actions[t], deviations[t] = a, deviation
        if keep is not None:
            keep["rates"].append(np.full(batch, np.nan) if rates is None else np.array(rates, dtype=float))
            keep["values"].append(pstate.values.copy())
            keep["signal_change"].append(np.zeros(batch) if change is None else change)
    if keep is None:
        return Rollout(actions, deviations)
    return Rollout(actions, deviations, *(np.stack(keep[k]) for k in ("rates", "values", "signal_change")))


def simulate(env: CostEnvironment, policies: list[Policy], seed: int, study: int,
             record: bool = False) -> dict[str, Rollout]:
    """Every policy on the same environment draws; streams spawned from ``(seed, study)``.

    Stream 0 feeds the environment and stream ``1 + k`` the ``k``-th policy of the list,
    so a policy's numbers do not depend on the policies listed after it.
    """
    draws = env.draw(stream(seed, study, 0))
    return {p.name: rollout(p, env, draws, stream(seed, study, 1 + k), record) for k, p in enumerate(policies)}
