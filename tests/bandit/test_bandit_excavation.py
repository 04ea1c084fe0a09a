"""The excavation study (thesis sec. 3.7): PIU and PIU-ED's action sequences."""

from __future__ import annotations

import numpy as np
import pytest

from stages.bandit.params import BanditParams, ExcavationParams
from stages.bandit.stage import THESIS_SEQUENCES, excavation_figures, simulate_excavation


def _sequences(params: BanditParams) -> dict[str, list[str]]:
    env, rollouts = simulate_excavation(params)
    return {name: [env.actions[a] for a in r.actions[:4, 0]] for name, r in rollouts.items()}


def test_piu_and_piu_ed_play_the_thesis_sequences() -> None:
    params = BanditParams(runs=20)
    env, rollouts = simulate_excavation(params)
    _, rows, _ = excavation_figures(env, rollouts, params)
    by_policy = {r["policy"]: r for r in rows}
    assert by_policy["piu"]["sequence"] == "raking,sweeping,chomping,chomping"  # fig. 3.10
    assert by_policy["piu_ed"]["sequence"] == "raking,sweeping,chomping,raking"  # fig. 3.13
    for policy in ("piu", "piu_ed"):
        assert by_policy[policy]["thesis_share"] == 1.0 and by_policy[policy]["crust_broken_share"] == 1.0
    assert by_policy["ucb1"]["thesis_sequence"] is None
    # The split comes from the break alone: 18.9 RGB x 0.056 = 1.058 > psi, rate 0.1058.
    ed = rollouts["piu_ed"]
    assert ed.signal_change[2, 0] == pytest.approx(18.95, abs=0.01)
    assert ed.rates[2, 0] == pytest.approx(0.1 * 0.056 * ed.signal_change[2, 0])
    assert np.allclose(np.delete(ed.rates[:, 0], 2), 0.1)
    # After the break, PIU-ED's raking value is the least; under PIU chomping's is.
    raking, chomping = env.actions.index("raking"), env.actions.index("chomping")
    assert ed.values[2, raking, 0] < ed.values[2, chomping, 0]
    assert rollouts["piu"].values[2, chomping, 0] < rollouts["piu"].values[2, raking, 0]


@pytest.mark.parametrize("raking_crust", [1.29, 1.325])
def test_sequences_hold_across_the_window_of_raking_crust_cost(raking_crust: float) -> None:
    excavation = ExcavationParams(crust_costs={"sweeping": 1.0, "raking": raking_crust, "chomping": 0.6})
    got = _sequences(BanditParams(runs=1, excavation=excavation))
    assert tuple(got["piu"]) == THESIS_SEQUENCES["piu"] and tuple(got["piu_ed"]) == THESIS_SEQUENCES["piu_ed"]


def test_outside_the_window_piu_ed_and_piu_agree() -> None:
    # Documented fragility (stages.bandit.params.ExcavationParams): 1.058 alpha is a small push.
    for raking_crust, both in ((1.2, THESIS_SEQUENCES["piu_ed"]), (1.4, THESIS_SEQUENCES["piu"])):
        excavation = ExcavationParams(crust_costs={"sweeping": 1.0, "raking": raking_crust, "chomping": 0.6})
        got = _sequences(BanditParams(runs=1, excavation=excavation))
        assert tuple(got["piu"]) == tuple(got["piu_ed"]) == both


def test_noisy_costs_keep_the_sequences_in_most_runs() -> None:
    params = BanditParams(runs=400, excavation=ExcavationParams(noise_cv=0.01))
    env, rollouts = simulate_excavation(params)
    _, rows, _ = excavation_figures(env, rollouts, params)
    shares = {r["policy"]: r["thesis_share"] for r in rows if r["thesis_share"] is not None}
    assert shares["piu"] > 0.85 and shares["piu_ed"] > 0.85  # ~0.95 and ~0.94 at 1000 runs
