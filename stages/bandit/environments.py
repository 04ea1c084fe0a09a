"""Cost environments of the obedient bandit: nominal costs, off-nominal costs, a signal.

An environment serves a batch of ``B`` independent runs at once (the last axis of every
array).
Per step it turns the actions taken into measured costs ``c(t) >= c_bar_a`` and, before
each decision, shows an optional exteroceptive signal ``phi(t)`` (a mean RGB of a camera
region of interest, thesis eq. 3.26). Randomness is drawn up front, by :meth:`draw`,
from an explicit ``numpy.random.Generator``, so every policy can face the same draws
(common random numbers: differences between policies are not sampling noise).

Off-nominal cost distribution (the thesis used measured ones; this is our choice):
the deviation ``Delta = c - c_bar`` of action ``i`` at step ``t`` is
``mu_i(t) * G`` with ``G ~ Gamma(k, 1/k)``, ``k = 1 / cv^2`` (mean 1, coefficient of
variation ``cv``). Gamma keeps costs at or above the nominal minimum (thesis sec. 3.1,
``c_bar_i <= mu_i``) and is right-skewed like energy overshoot from slip; ``cv = 0``
makes it deterministic. The signal adds Gaussian noise of ``signal_noise`` per channel.

Mobility scenarios mix two terrains (``deviation_optimal``: driving behaves, 16 kJ/m on
average; ``deviation_suboptimal``: driving slips, 30 kJ/m, and inchworming at 27 kJ/m is
OMAB-optimal; see :mod:`stages.bandit.params` for the numerical test): stationary on
either, a step from one to the other at ``change_step``, or a linear drift from
``change_step`` to ``drift_end_step``. Only driving's deviation differs between them.

Units: costs in the study's unit (kJ/m for mobility, kJ/cm^3 for excavation); the
signal in 8-bit RGB units (0-255), channel-major ``(3, B)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from stages.bandit.params import SCENARIOS, ExcavationParams, MobilityParams


def require_generator(rng: object) -> np.random.Generator:
    """``rng`` itself; anything but a Generator (``None`` above all) is refused."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"expected a seeded numpy.random.Generator, got {rng!r}; "
                        "pass np.random.default_rng(seed): global randomness is never used")
    return rng


def stream(seed: int, *key: int) -> np.random.Generator:
    """An independent Generator for ``key`` (study, stream, ...) under the root ``seed``."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise TypeError(f"expected an integer seed, got {seed!r}")
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=tuple(key)))


def gamma_multipliers(rng: np.random.Generator, cv: float, runs: int, steps: int) -> np.ndarray:
    """Mean-1 gamma factors of shape ``(steps, runs)`` (all ones when ``cv`` is 0).

    Drawn run-major, so run ``r``'s factors are the same whatever ``runs`` is.
    """
    require_generator(rng)
    if cv == 0.0:
        return np.ones((steps, runs))
    shape = 1.0 / cv**2
    return np.ascontiguousarray((rng.standard_gamma(shape, size=(runs, steps)) / shape).T)


def _signal_noise(rng: np.random.Generator, sd: float, runs: int, steps: int) -> np.ndarray:
    """Gaussian RGB noise ``(steps + 1, 3, runs)``, run-major like :func:`gamma_multipliers`."""
    noise = rng.standard_normal((runs, steps + 1, 3), dtype=np.float32)
    return np.ascontiguousarray(np.float32(sd) * noise.transpose(1, 2, 0))


@dataclass(frozen=True)
class Draws:
    """The random inputs of one batch: cost factors ``(T, B)``, signal noise ``(T+1, 3, B)``."""

    cost: np.ndarray
    signal: np.ndarray | None


class CostEnvironment(ABC):
    """A batch of cost processes over the same actions.

    Attributes:
        actions: action names, in table order.
        nominal: ``(A,)`` nominal (minimum) cost per action, in ``unit``.
        preferred: index of the operator-preferred action ``P``.
        unit: cost unit (``"kJ/m"``, ``"kJ/cm^3"``).
        steps: decision steps ``T``.
        batch: runs ``B`` served at once.
    """

    actions: tuple[str, ...]
    nominal: np.ndarray
    preferred: int
    unit: str
    steps: int
    batch: int

    @abstractmethod
    def draw(self, rng: np.random.Generator) -> Draws:
        """All random inputs of the batch, from ``rng``."""

    @abstractmethod
    def start(self, draws: Draws) -> dict[str, np.ndarray]:
        """The mutable state of a fresh batch (e.g. the crust of each run)."""

    @abstractmethod
    def cost(self, state: dict[str, np.ndarray], t: int, actions: np.ndarray, draws: Draws) -> np.ndarray:
        """Measured costs ``(B,)`` of ``actions`` at step ``t``; may advance ``state``."""

    def signal(self, state: dict[str, np.ndarray], t: int, draws: Draws) -> np.ndarray | None:
        """The signal ``(3, B)`` seen before deciding step ``t`` (``t`` in ``0..T``), or None."""
        return None


def scenario_weights(name: str, steps: int, change: int, drift_end: int) -> np.ndarray:
    """Weight ``w(t)`` of the suboptimal terrain for ``t = 0..steps`` (``steps + 1`` values).

    Terrain at step ``t`` mixes ``(1 - w) * optimal + w * suboptimal``: stationary
    scenarios hold ``w`` at 0 or 1, steps switch at ``change``, drifts ramp linearly from
    ``change`` to ``drift_end``.
    """
    t = np.arange(steps + 1, dtype=float)
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    if name.startswith("stationary"):
        return np.full_like(t, 1.0 if name == "stationary_suboptimal" else 0.0)
    if name.startswith("step"):
        w = (t >= change).astype(float)
    else:
        w = np.clip((t - change) / (drift_end - change), 0.0, 1.0)
    return w if name.endswith("to_suboptimal") else 1.0 - w


class MobilityEnvironment(CostEnvironment):
    """Mobility scenarios of thesis fig. 3.6: ``runs`` runs per scenario, scenario-major.

    Run ``b`` of the batch serves scenario ``b // runs``. Only the terrain mix changes over time; the
    signal is the terrain's colour at the step about to be taken (what the camera sees
    ahead), so a step change shows one jump and a drift many changes below the deadband.
    """

    unit = "kJ/m"

    def __init__(self, params: MobilityParams, runs: int) -> None:
        self.params = params
        self.actions = tuple(params.nominal_costs)
        self.nominal = np.array(list(params.nominal_costs.values()))
        self.preferred = self.actions.index(params.preferred)
        self.steps, self.runs = params.steps, runs
        self.scenarios = tuple(params.scenarios)
        self.batch = runs * len(self.scenarios)
        self.weights = np.stack([scenario_weights(s, params.steps, params.change_step, params.drift_end_step)
                                 for s in self.scenarios], axis=1)  # (T+1, S)
        good = np.array(list(params.deviation_optimal.values()))
        bad = np.array(list(params.deviation_suboptimal.values()))
        w = self.weights[:, :, None]
        self.mean_deviation = (1.0 - w) * good + w * bad  # (T+1, S, A), kJ/m
        self._flat_mean = self.mean_deviation.reshape(params.steps + 1, -1)
        self._flat_offset = np.repeat(np.arange(len(self.scenarios)) * len(self.actions), runs)
        rgb_good, rgb_bad = np.array(params.signal_rgb_optimal), np.array(params.signal_rgb_suboptimal)
        colour = (1.0 - w) * rgb_good + w * rgb_bad  # (T+1, S, 3), RGB
        self._colour = np.ascontiguousarray(colour.transpose(0, 2, 1))  # (T+1, 3, S)
        self._scenario_of_row = np.repeat(np.arange(len(self.scenarios)), runs)

    def draw(self, rng: np.random.Generator) -> Draws:
        """Per-scenario blocks, so a scenario's draws do not depend on which others run."""
        require_generator(rng)
        streams = [g.spawn(2) for g in rng.spawn(len(self.scenarios))]  # (cost, signal) per scenario
        cost = np.concatenate(
            [gamma_multipliers(c, self.params.noise_cv, self.runs, self.steps) for c, _ in streams], axis=1)
        sd = self.params.signal_noise
        signal = None if sd == 0.0 else np.concatenate(
            [_signal_noise(s, sd, self.runs, self.steps) for _, s in streams], axis=2)
        return Draws(cost, signal)

    def start(self, draws: Draws) -> dict[str, np.ndarray]:
        return {}  # terrain depends on time only

    def cost(self, state: dict[str, np.ndarray], t: int, actions: np.ndarray, draws: Draws) -> np.ndarray:
        mean = self._flat_mean[t].take(self._flat_offset + actions)
        return self.nominal.take(actions) + mean * draws.cost[t]

    def signal(self, state: dict[str, np.ndarray], t: int, draws: Draws) -> np.ndarray:
        colour = self._colour[t].take(self._scenario_of_row, axis=1)
        return colour if draws.signal is None else colour + draws.signal[t]


class ExcavationEnvironment(CostEnvironment):
    """Scripted substrate of thesis sec. 3.7: a crust only ``crust_breakers`` break, then sand.

    A run's substrate changes when it plays a breaker on the crust; the cost of that
    action is still the crust's, and the signal seen afterwards is the sand's colour.
    """

    unit = "kJ/cm^3"

    def __init__(self, params: ExcavationParams, runs: int) -> None:
        self.params = params
        self.actions = tuple(params.nominal_costs)
        self.nominal = np.array(list(params.nominal_costs.values()))
        self.preferred = self.actions.index(params.preferred)
        self.steps, self.runs, self.batch = params.steps, runs, runs
        self.crust_deviation = np.array(list(params.crust_costs.values())) - self.nominal
        self.sand_deviation = np.array(list(params.sand_costs.values())) - self.nominal
        self.breaks = np.array([a in params.crust_breakers for a in self.actions])
        self.crust_rgb, self.sand_rgb = np.array(params.crust_rgb), np.array(params.sand_rgb)

    def draw(self, rng: np.random.Generator) -> Draws:
        require_generator(rng)
        cost_rng, signal_rng = rng.spawn(2)
        cost = gamma_multipliers(cost_rng, self.params.noise_cv, self.runs, self.steps)
        sd = self.params.signal_noise
        signal = None if sd == 0.0 else _signal_noise(signal_rng, sd, self.runs, self.steps)
        return Draws(cost, signal)

    def start(self, draws: Draws) -> dict[str, np.ndarray]:
        return {"crust": np.ones(self.batch, dtype=bool)}

    def cost(self, state: dict[str, np.ndarray], t: int, actions: np.ndarray, draws: Draws) -> np.ndarray:
        crust = state["crust"]
        mean = np.where(crust, self.crust_deviation.take(actions), self.sand_deviation.take(actions))
        state["crust"] = crust & ~self.breaks.take(actions)
        return self.nominal.take(actions) + mean * draws.cost[t]

    def signal(self, state: dict[str, np.ndarray], t: int, draws: Draws) -> np.ndarray:
        colour = np.where(state["crust"], self.crust_rgb[:, None], self.sand_rgb[:, None])
        return colour if draws.signal is None else colour + draws.signal[t]
