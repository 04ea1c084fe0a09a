"""The thesis's mobility findings (sec. 3.6, fig. 3.6) hold in the stage's summaries.

Two seeds of 300 runs per scenario each (the stage's default is 1000). Measured at
1000 runs, seed 0 (kJ/m): stationary optimal: D = -3000 for PIU and UCB1, -2662 for
epsilon-greedy; stationary suboptimal: PIU 2721 against 1132 and 1029, slope 5.4 kJ/m
per step where the comparison policies' steepest final slopes are 7.5 (epsilon-greedy)
and 6.9 (UCB1), both in drift_to_suboptimal; adaptation (steps after t = 150, at least
9 with the 10-step window), PIU vs epsilon-greedy vs UCB1: step_to_suboptimal
11 / 193 / 164, step_to_optimal 9 / 88 / never, drift_to_suboptimal 118 / never / 330,
drift_to_optimal 86 / 211 / never. Over seeds 0-9 at 300 runs PIU led by 73 steps or more.
"""

from __future__ import annotations

import math

import pytest

from stages.bandit import metrics
from stages.bandit.params import BanditParams
from stages.bandit.stage import simulate_mobility

CHANGES = ("step_to_suboptimal", "step_to_optimal", "drift_to_suboptimal", "drift_to_optimal")


@pytest.fixture(scope="module", params=[0, 1], ids=["seed0", "seed1"])
def summary(request) -> dict[tuple[str, str], dict]:
    params = BanditParams(seed=request.param, runs=300)
    env, rollouts = simulate_mobility(params)
    _, rows = metrics.mobility_figures(env, rollouts, params)
    return {(r["scenario"], r["policy"]): r for r in rows}


def _final(summary, scenario, policy):
    row = summary[(scenario, policy)]
    return row["final_disappointment_lo"], row["final_disappointment_mean"], row["final_disappointment_hi"]


def test_piu_and_ucb_reach_satisfaction_when_the_preferred_mode_is_optimal(summary) -> None:
    eps_lo, eps, _ = _final(summary, "stationary_optimal", "epsilon_greedy")
    for policy in ("piu", "ucb1"):
        _, mean, hi = _final(summary, "stationary_optimal", policy)
        # Both keep driving: 500 steps x (1 - 7) kJ/m.
        assert mean == pytest.approx(-3000.0, rel=0.01)
        assert hi < eps_lo < 0.0  # negative, and better than epsilon-greedy's exploration (~ -2660)
    assert eps == pytest.approx(-2662.0, rel=0.02)


def test_piu_is_worst_but_shallow_when_stationary_and_preferred_not_optimal(summary) -> None:
    piu_lo, piu, _ = _final(summary, "stationary_suboptimal", "piu")
    for policy in ("epsilon_greedy", "ucb1"):
        assert piu_lo > _final(summary, "stationary_suboptimal", policy)[2]  # ~2720 against ~1130 / ~1030
    assert piu == pytest.approx(2721.0, rel=0.03)
    # PIU-ED sees no signal jump on stationary terrain: it is PIU.
    assert _final(summary, "stationary_suboptimal", "piu_ed")[1] == pytest.approx(piu, rel=0.01)
    # Shallow: PIU's rising slope (~5.4) is below the steepest of each comparison policy
    # under the other scenarios (thesis: "relative to that of the comparison policies").
    piu_slope = summary[("stationary_suboptimal", "piu")]["slope_hi"]
    assert 0.0 < piu_slope < 6.0
    for policy in ("epsilon_greedy", "ucb1"):
        steepest = max(r["slope_lo"] for (s, p), r in summary.items() if p == policy and s != "stationary_suboptimal")
        assert steepest > piu_slope + 1.0  # ~7.5 and ~6.9


@pytest.mark.parametrize("scenario", CHANGES)
def test_piu_adapts_first_after_steps_and_drifts(summary, scenario) -> None:
    def steps(policy: str) -> float:
        value = summary[(scenario, policy)]["adaptation_steps"]
        return math.inf if value is None else value

    assert summary[(scenario, "piu")]["change_step"] == 150
    assert steps("piu") < 130  # 9 to 124 steps over seeds 0-9
    for rival in ("epsilon_greedy", "ucb1"):
        assert steps("piu") < steps(rival), f"{rival} adapted before PIU in {scenario}"
        assert steps("piu_ed") < steps(rival)
    if scenario.startswith("step"):
        assert steps("piu") <= 12  # within a few steps of the smallest measurable, 9


def test_stationary_rows_have_no_adaptation(summary) -> None:
    for (scenario, _), row in summary.items():
        if scenario.startswith("stationary"):
            assert row["change_step"] is None and row["adaptation_steps"] is None
