"""Stiction labels of pile objects (stages.piles.stiction): bound against pull tests, bad input."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest

from pipeline.errors import ConfigError, InputError
from pipeline.params import validate
from pipeline.runner import episode_rng
from schemas.stiction import CHECKED_PULLS, STICTION_V2
from stages.piles.object_labels import StictionParams, label_problem
from stages.piles.perception import PilePerceptionParams
from stages.piles.stiction import label_pile, ok_piles, summarise
from stages.stiction.graph import Body, WrenchGraph
from stages.stiction.grasp import GraspLimits
from stages.stiction.manifold import ContactForce, StictionProblem
from stages.tasks import TASKS
from stages.tasks.physics import PhysicsParams

pytestmark = pytest.mark.sim
UP = np.array([0.0, 0.0, 1.0])
TOP_GRASP = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 0.1], [0, 0, 0, 1.0]])


def _on_ground(mass: float = 5.0, mu: float = 0.5) -> StictionProblem:
    return StictionProblem(mass, np.zeros(3), (ContactForce([0, 0, -0.1], UP, mu, "support"),))


def _no_nan(row: dict) -> None:
    bad = {k: v for k, v in row.items() if isinstance(v, float) and not math.isfinite(v)}
    assert not bad, bad


@pytest.fixture(scope="module")
def default_piles() -> list[dict]:
    """The first five default piles, labelled and pull-tested."""
    task, physics, params = TASKS.get("piles"), PhysicsParams(), StictionParams()
    rows = []
    for e in range(5):
        result = task.simulate_episode(task.default_params(), physics, e, episode_rng(0, "piles", e))
        if result.episode["status"] == "ok":
            rows += label_pile(result.episode, result.objects, physics, params, episode_rng(0, "piles.stiction", e))
    return rows


def test_the_bound_holds_against_the_pull_test_on_default_piles(default_piles) -> None:
    checked = [r for r in default_piles if r["pull_status"] in CHECKED_PULLS]
    assert len(checked) >= 15
    failed = [(r["episode"], r["object"], r["bound_n"], r["true_force_n"]) for r in checked if not r["bound_held"]]
    assert len(failed) <= 0.1 * len(checked), failed
    summary = summarise(pa.Table.from_pylist(default_piles, schema=STICTION_V2.arrow()))
    assert summary["bound_held_share"] >= 0.9 and summary["median_bound_ratio"] >= 1.0
    for r in default_piles:
        _no_nan(r)
        assert r["bound_held"] == (r["pull_status"] == "moved" and r["bound_n"] >= r["true_force_n"])
        assert abs(np.linalg.norm([r["extraction_x"], r["extraction_y"], r["extraction_z"]]) - 1) < 1e-9
        assert (r["measured_status"] == "skipped") == (r["pull_status"] != "moved")
        if r["measured_status"] in ("skipped", "unstable"):
            assert r["measured_force_n"] == 0.0 and r["measured_error"] == 0.0
        assert r["measured_bound_held"] == (r["measured_status"] == "moved" and r["bound_n"] >= r["measured_force_n"])


def test_the_wrist_measures_the_pull_tests_force_on_default_piles(default_piles) -> None:
    """Through the simulated wrist sensor and appendix A, the measured force stays near the ideal one."""
    measured = [r for r in default_piles if r["measured_status"] == "moved"]
    assert len(measured) >= 0.8 * sum(r["pull_status"] == "moved" for r in default_piles)
    errors = [abs(r["measured_error"]) for r in measured]
    assert float(np.median(errors)) < 0.1, errors
    summary = summarise(pa.Table.from_pylist(default_piles, schema=STICTION_V2.arrow()))
    assert summary["measured"] == len(measured) and summary["measured_bound_held_share"] >= 0.8


def test_a_lone_object_is_labelled_near_coulombs_pull() -> None:
    """5 kg on the ground, mu 0.5: the extraction vector is mu m g / sqrt(1 + mu^2) = 21.9 N,
    atan(mu) above horizontal; its bound covers it; a top grasp can take it."""
    row = label_problem(_on_ground(), TOP_GRASP, StictionParams(), np.random.default_rng(0))
    expected = 0.5 * 5.0 * 9.81 / math.sqrt(1.25)
    assert row["status"] == "ok" and row["extraction_force_n"] == pytest.approx(expected, rel=0.15)
    assert row["bound_n"] >= row["nominal_force_n"] >= expected * 0.999
    assert math.degrees(math.asin(row["extraction_z"])) == pytest.approx(26.57, abs=12.0)
    assert row["lift_force_n"] == pytest.approx(5.0 * 9.81) and row["extractable"]
    _no_nan(row)


def test_limits_decide_extractable() -> None:
    heavy = _on_ground(mass=100.0)  # extraction ~440 N
    params = StictionParams(grasp={"max_force_n": 100.0, "max_torque_nm": 100.0})
    row = label_problem(heavy, TOP_GRASP, params, np.random.default_rng(0))
    assert not row["extractable"] and row["viable_share"] == 0.0 and row["grasp_usage"] > 1.0


def test_a_wedged_object_is_unbounded_with_a_finite_stand_in() -> None:
    """Between two vertical walls (impenetrable supports) nothing moves it: status unbounded."""
    walls = (ContactForce([0.1, 0, 0], [-1, 0, 0], 0.8, "support"), ContactForce([-0.1, 0, 0], [1, 0, 0], 0.8, "support"),
             ContactForce([0, 0.1, 0], [0, -1, 0], 0.8, "support"), ContactForce([0, -0.1, 0], [0, 1, 0], 0.8, "support"),
             ContactForce([0, 0, -0.1], UP, 0.8, "support"))
    row = label_problem(StictionProblem(3.0, np.zeros(3), walls), TOP_GRASP, StictionParams(), np.random.default_rng(0))
    assert row["status"] == "unbounded" and row["bound_n"] > 3.0 * 9.81
    _no_nan(row)


def test_an_object_that_cannot_rest_is_labelled_zero() -> None:
    slope = ContactForce([0, 0, -0.1], [-math.sqrt(0.5), 0, math.sqrt(0.5)], 0.3, "support")
    row = label_problem(StictionProblem(1.0, np.zeros(3), (slope,)), TOP_GRASP, StictionParams(), np.random.default_rng(0))
    assert row["status"] == "cannot_rest" and row["extraction_force_n"] == 0.0 and row["bound_n"] == 0.0
    _no_nan(row)


def test_a_grasp_pose_that_is_not_rigid_is_an_input_error() -> None:
    for bad in (np.diag([1.0, 1.0, -1.0, 1.0]), np.diag([2.0, 1.0, 1.0, 1.0]), np.eye(3)):
        with pytest.raises(InputError):
            label_problem(_on_ground(), bad, StictionParams(), np.random.default_rng(0))


@pytest.mark.parametrize(("model", "raw", "key"), [
    (StictionParams, {"grasp": {"max_force_n": 0.0}}, "max_force_n"),
    (StictionParams, {"grasp": {"max_torque_nm": -5.0}}, "max_torque_nm"),
    (StictionParams, {"sigma_mu": -0.1}, "sigma_mu"),
    (PilePerceptionParams, {"density_kg_m3": 0.0}, "density_kg_m3"),
    (PilePerceptionParams, {"assumed_mu": -0.2}, "assumed_mu"),
])
def test_bad_parameters_are_config_errors_naming_the_key(model, raw: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        validate(model, raw, source="params.yaml")
    with pytest.raises(ConfigError, match="max_force"):
        GraspLimits(0.0, 1.0)


def test_bad_masses_and_friction_are_input_errors() -> None:
    with pytest.raises(InputError, match="mass"):
        Body("o0", 0.0, [0, 0, 0])
    with pytest.raises(InputError, match="mass"):
        StictionProblem(-1.0, np.zeros(3))
    with pytest.raises(InputError, match="mu"):
        ContactForce([0, 0, 0], UP, -0.1, "support")
    episodes = pa.Table.from_pylist([{"episode": 0, "status": "ok"}])
    for column, value in (("mass_kg", 0.0), ("mass_kg", -3.0), ("mu", -0.1), ("volume_m3", 0.0)):
        row = {"episode": 0, "object": 0, "mass_kg": 2.0, "mu": 0.5, "volume_m3": 0.01, column: value}
        with pytest.raises(InputError, match=f"episode 0 object 0: {column}"):
            ok_piles(episodes, pa.Table.from_pylist([row]))


def test_no_contact_at_all_falls_back_to_the_unseen_support() -> None:
    graph = WrenchGraph([Body("o0", 2.0, [0, 0, 1.0])], [])
    row = label_problem(graph.problem("o0"), TOP_GRASP, StictionParams(), np.random.default_rng(0))
    assert row["status"] == "ok" and row["lift_force_n"] == pytest.approx(2.0 * 9.81)
    _no_nan(row)
