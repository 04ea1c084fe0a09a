"""Policies and environments against the thesis's formulas on tiny hand-checked batches."""

from __future__ import annotations

import numpy as np
import pytest

from stages.bandit.environments import Draws, MobilityEnvironment, gamma_multipliers, scenario_weights, stream
from stages.bandit.params import MobilityParams
from stages.bandit.policies import PIU, PIUED, UCB1, EpsilonGreedy, make_policies, rollout, simulate

NOMINAL = np.array([15.0, 25.0, 32.5, 50.0])  # kJ/m, driving first (P = 0)


def test_piu_updates_every_value_every_step() -> None:
    piu = PIU(NOMINAL, 0, 7.0, alpha=0.1)
    state = piu.start(2)
    assert np.array_equal(state.values[:, 0], [-7.0, 0.0, 0.0, 0.0])  # Q(0) = -lambda 1{P}
    assert list(piu.choose(state, 0, None)) == [0, 0]
    piu.update(state, np.array([0, 1]), np.array([20.0, 3.0]), None)
    # eq. 3.21: Q += alpha (q - Q), q_i = Delta 1{a=i} - lambda 1{i=P}
    assert np.allclose(state.values[:, 0], [-7.0 + 0.1 * 20.0, 0.0, 0.0, 0.0])
    assert np.allclose(state.values[:, 1], [-7.0, 0.3, 0.0, 0.0])
    # Q_P = -5 < 0: run 0 keeps driving; run 1's values are all <= 0, P the least.
    assert list(piu.choose(state, 1, None)) == [0, 0]


def test_active_set_ties_go_to_the_cheapest_nominal_mode() -> None:
    piu = PIU(NOMINAL, 0, 7.0, alpha=0.5)
    state = piu.start(1)
    piu.update(state, np.array([0]), np.array([30.0]), None)  # Q_P = -7 + 0.5 * 30 = 8 > 0
    assert piu.choose(state, 1, None)[0] == 1  # inchworming: cheapest of the three untouched zeros
    shuffled = PIU(NOMINAL[[2, 0, 3, 1]], 1, 7.0, alpha=0.5)
    state = shuffled.start(1)
    shuffled.update(state, np.array([1]), np.array([30.0]), None)
    assert shuffled.choose(state, 1, None)[0] == 3  # 25 kJ/m, wherever it sits


def test_piu_ed_rate_follows_eq_3_24() -> None:
    ed = PIUED(NOMINAL, 0, 7.0, alpha=0.1, psi=0.56, signal_scale=0.056)
    change = np.array([0.0, 6.9, 10.0, 18.9, 1000.0])  # RGB L2 norms
    rate = ed.rate(change, len(change))
    # 0.386 and 0.56 are inside the deadband; 18.9 * 0.056 = 1.058; capped at 1.
    assert np.allclose(rate, [0.1, 0.1, 0.1, 0.1 * 1.0584, 1.0])
    assert np.allclose(ed.rate(None, 2), 0.1)


def test_ucb_starts_on_the_preferred_mode_and_explores_by_its_bonus() -> None:
    ucb = UCB1(NOMINAL, 0, 7.0)
    state = ucb.start(1)
    assert ucb.choose(state, 0, None)[0] == 0  # ln(1) = 0: the prior decides
    ucb.update(state, np.array([0]), np.array([30.0]), None)  # Q_P = 23
    assert ucb.choose(state, 1, None)[0] == 1
    assert state.plays[0, 0] == 1 and state.values[0, 0] == pytest.approx(23.0)


def test_epsilon_greedy_explores_at_rate_epsilon() -> None:
    eps = EpsilonGreedy(NOMINAL, 0, 7.0, epsilon=0.2)
    state = eps.start(100_000)
    u = np.random.default_rng(3).random(100_000)
    actions = eps.choose(state, 0, u)
    off = np.bincount(actions, minlength=4) / len(actions)
    # greedy P w.p. 0.8, plus each action w.p. 0.2 / 4
    assert off == pytest.approx([0.85, 0.05, 0.05, 0.05], abs=0.005)
    assert np.all(EpsilonGreedy(NOMINAL, 0, 7.0, epsilon=0.0).choose(state, 0, u) == 0)


def test_scenario_weights_step_and_drift() -> None:
    assert scenario_weights("step_to_suboptimal", 10, 3, 6).tolist() == [0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1]
    drift = scenario_weights("drift_to_optimal", 10, 3, 6)
    assert drift[[0, 3, 4, 6, 10]].tolist() == pytest.approx([1, 1, 2 / 3, 0, 0])
    assert scenario_weights("stationary_suboptimal", 4, 1, 2).tolist() == [1, 1, 1, 1, 1]


def test_costs_never_undercut_the_nominal_and_have_the_chosen_mean() -> None:
    env = MobilityEnvironment(MobilityParams(scenarios=("stationary_suboptimal",)), runs=2000)
    draws = env.draw(stream(0, 9))
    costs = np.stack([env.cost({}, t, np.zeros(env.batch, dtype=np.intp), draws) for t in range(50)])
    assert costs.min() >= 15.0
    assert (costs - 15.0).mean() == pytest.approx(15.0, rel=0.01)  # deviation_suboptimal of driving
    assert (costs - 15.0).std() / 15.0 == pytest.approx(0.5, rel=0.05)  # noise_cv


def test_randomness_is_explicit_and_reproducible() -> None:
    with pytest.raises(TypeError, match="Generator"):
        gamma_multipliers(None, 0.5, 3, 4)
    env = MobilityEnvironment(MobilityParams(steps=40, change_step=10, drift_end_step=20, slope_window=5), runs=6)
    policies = make_policies(env.nominal, env.preferred, 7.0, 0.1, 0.1, 0.56, 0.056)
    with pytest.raises(TypeError, match="Generator"):
        rollout(policies[0], env, env.draw(stream(0, 0)), None)
    with pytest.raises(TypeError, match="integer seed"):
        stream(None, 0)
    a, b = simulate(env, policies, 7, 0), simulate(env, policies, 7, 0)
    c = simulate(env, policies, 8, 0)
    for name in a:
        assert np.array_equal(a[name].actions, b[name].actions)
        assert np.array_equal(a[name].deviations, b[name].deviations)
    assert not np.array_equal(a["epsilon_greedy"].deviations, c["epsilon_greedy"].deviations)


def test_runs_are_the_same_whatever_the_batch_size() -> None:
    few = gamma_multipliers(stream(1, 0), 0.5, 3, 20)
    many = gamma_multipliers(stream(1, 0), 0.5, 10, 20)
    assert np.array_equal(few, many[:, :3])


def test_rollout_records_rates_values_and_signal_on_request() -> None:
    env = MobilityEnvironment(MobilityParams(scenarios=("step_to_suboptimal",), signal_noise=0.0), runs=3)
    ed = PIUED(env.nominal, env.preferred, 7.0, alpha=0.1, psi=0.56, signal_scale=0.056)
    r = rollout(ed, env, Draws(np.ones((env.steps, 3)), None), stream(0, 1), record=True)
    assert r.values.shape == (env.steps, 4, 3) and r.rates.shape == (env.steps, 3)
    # The terrain colour jumps 18.9 between the signals before steps 149 and 150.
    assert np.allclose(r.signal_change[149], 18.9, atol=0.01) and np.allclose(np.delete(r.signal_change, 149, 0), 0)
    assert np.allclose(r.rates[149], 0.1 * 0.056 * r.signal_change[149]) and np.allclose(r.rates[148], 0.1)
