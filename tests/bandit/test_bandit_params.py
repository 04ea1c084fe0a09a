"""``bandit`` parameters: thesis defaults, and bad input named by its key path."""

from __future__ import annotations

import pytest

from pipeline.errors import ConfigError
from pipeline.params import params_hash, validate
from stages.bandit.params import SCENARIOS, BanditParams


def test_defaults_are_the_thesis_values() -> None:
    p = BanditParams()
    m, e = p.mobility, p.excavation
    assert p.runs >= 1000 and (p.psi, p.signal_scale) == (0.56, 0.056)
    assert m.nominal_costs == {"driving": 15.0, "inchworming": 25.0, "sculling": 32.5, "wheel_walking": 50.0}
    assert (m.preferred, m.epsilon, m.alpha, m.preference_lambda) == ("driving", 0.1, 0.1, 7.0)
    assert (m.steps, m.change_step, m.drift_end_step, m.scenarios) == (500, 150, 300, SCENARIOS)
    assert e.nominal_costs == {"sweeping": 0.025, "raking": 0.05, "chomping": 0.1}
    assert (e.preferred, e.alpha, e.preference_lambda, e.crust_breakers) == ("raking", 0.1, 0.05, ("chomping",))


@pytest.mark.parametrize(
    ("raw", "expected"),
    [
        ({"mobility": {"preference_lambda": 0}}, "mobility.preference_lambda = 0: Input should be greater than 0"),
        ({"excavation": {"preference_lambda": -0.1}}, "excavation.preference_lambda = -0.1: Input should be greater"),
        ({"mobility": {"alpha": 0}}, "mobility.alpha = 0: Input should be greater than 0"),
        ({"mobility": {"alpha": 1.0}}, "mobility.alpha = 1.0: Input should be less than 1"),
        ({"mobility": {"epsilon": -0.1}}, "mobility.epsilon = -0.1: Input should be greater than or equal to 0"),
        ({"excavation": {"epsilon": 1.5}}, "excavation.epsilon = 1.5: Input should be less than or equal to 1"),
        ({"mobility": {"preferred": "flying"}}, "mobility.preferred = 'flying': 'flying' is not among the actions"),
        ({"excavation": {"preferred": "drilling"}}, "excavation.preferred = 'drilling': 'drilling' is not among"),
        ({"mobility": {"nominal_costs": {"driving": 0, "inchworming": 25.0, "sculling": 32.5, "wheel_walking": 50.0}}},
         "mobility.nominal_costs.driving = 0: Input should be greater than 0"),
        ({"excavation": {"nominal_costs": {"sweeping": -1, "raking": 0.05, "chomping": 0.1}}},
         "excavation.nominal_costs.sweeping = -1: Input should be greater than 0"),
        ({"excavation": {"crust_costs": {"sweeping": 0.01, "raking": 1.3, "chomping": 0.6}}},
         "excavation.crust_costs = {'sweeping': 0.01, 'raking': 1.3, 'chomping': 0.6}: costs below the nominal"),
        ({"mobility": {"deviation_suboptimal": {"driving": 5, "inchworming": 2, "sculling": 3, "wheel_walking": 4}}},
         "mobility.deviation_suboptimal"),
        ({"mobility": {"deviation_optimal": {"driving": 12, "inchworming": 2, "sculling": 3, "wheel_walking": 4}}},
         "the preferred mode must be optimal here"),
        ({"mobility": {"deviation_optimal": {"driving": 1, "inchworming": 2}}}, "needs one value per action"),
        ({"mobility": {"scenarios": ["stationary_optimal", "sideways"]}}, "mobility.scenarios"),
        ({"mobility": {"change_step": 300}}, "need change_step < drift_end_step <= steps"),
        ({"excavation": {"crust_breakers": ["hammering"]}}, "excavation.crust_breakers"),
        ({"seed": None}, "seed = None: Input should be a valid integer"),
        ({"mobility": {"lambda": 7}}, "mobility.lambda: unknown key."),
    ],
)
def test_bad_input_names_the_parameter(raw: dict, expected: str) -> None:
    with pytest.raises(ConfigError) as error:
        validate(BanditParams, raw, source="params.yaml")
    assert expected in str(error.value)


def test_renamed_actions_validate_together() -> None:
    raw = {"excavation": {"nominal_costs": {"scoop": 0.02, "drill": 0.2}, "preferred": "drill",
                          "crust_costs": {"scoop": 1.0, "drill": 0.3}, "sand_costs": {"scoop": 0.02, "drill": 0.2},
                          "crust_breakers": ["drill"]}}
    p = validate(BanditParams, raw)
    assert p.excavation.preferred == "drill"
    assert params_hash(p) != params_hash(BanditParams())
