"""Task ``piles``: sampling, settle, the tables' contacts at rest, and parameter errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import ConfigError
from pipeline.params import validate
from pipeline.runner import episode_rng
from schemas.piles import PILE_EPISODES_V1, PILE_OBJECTS_V1, SHAPES
from stages.tasks import TASKS
from stages.tasks.physics import PhysicsParams
from stages.tasks.piles.contacts import object_contact_summary
from stages.tasks.piles.task import PilesParams, final_scene

pytestmark = pytest.mark.sim
TASK = TASKS.get("piles")


@pytest.fixture(scope="module")
def pile():
    params = PilesParams(n_objects=(5, 5))
    return TASK.simulate_episode(params, PhysicsParams(), 3, episode_rng(0, "piles", 3))


def test_a_pile_settles_with_its_tables_complete(pile) -> None:
    assert pile.episode["status"] == "ok" and pile.episode["n_objects"] == 5
    assert set(PILE_EPISODES_V1.column_names()) - {"seed", "episode_seed"} == set(pile.episode)
    assert all(set(row) == set(PILE_OBJECTS_V1.column_names()) for row in pile.objects)
    for row in pile.objects:
        assert row["shape"] in SHAPES and 1.0 <= row["mass_kg"] <= 30.0 and 0.3 <= row["mu"] <= 0.9
        assert row["mass_kg"] == pytest.approx(row["density_kg_m3"] * row["volume_m3"], rel=1e-9)
        assert all(math.isfinite(v) for v in row.values() if isinstance(v, float))
        assert row["supports"], "every object rests on something"
        assert row["com_z_m"] > 0.0 and row["final_speed_m_s"] < 0.05
    # Supports are a subset of what an object touches (or the ground).
    for row in pile.objects:
        assert set(row["supports"]) <= set(row["touching"]) | {-1}
    assert pile.trajectory_poses.shape == (len(pile.trajectory_times_s), 5, 7)
    assert np.all(np.diff(pile.trajectory_times_s) >= 0)


def test_the_rebuilt_scene_has_the_same_contacts_at_rest(pile) -> None:
    model, data = final_scene(pile.episode, pile.objects, PhysicsParams())
    rebuilt = object_contact_summary(model, data, len(pile.objects))
    for row, again in zip(pile.objects, rebuilt):
        assert again["supports"] == row["supports"] and again["touching"] == row["touching"]
        body = model.body(f"o{row['object']}").id
        assert model.body_mass[body] == pytest.approx(row["mass_kg"], rel=1e-9)
        assert np.allclose(data.xipos[body], [row["com_x_m"], row["com_y_m"], row["com_z_m"]], atol=1e-9)


def test_the_same_generator_gives_the_same_pile() -> None:
    params = PilesParams(n_objects=(3, 3))
    a = TASK.simulate_episode(params, PhysicsParams(), 0, episode_rng(0, "piles", 0))
    b = TASK.simulate_episode(params, PhysicsParams(), 0, episode_rng(0, "piles", 0))
    assert a.objects == b.objects and a.episode == b.episode


@pytest.mark.parametrize(("override", "key"), [
    ({"mass_kg": [0.0, 30.0]}, "mass_kg"),
    ({"mu": [-0.1, 0.5]}, "mu"),
    ({"density_kg_m3": [-1.0, 100.0]}, "density_kg_m3"),
    ({"shapes": ["box", "sphere"]}, "shapes"),
    ({"n_objects": [0, 8]}, "n_objects"),
])
def test_bad_task_parameters_are_config_errors_naming_the_key(override: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        validate(PilesParams, override, source="tasks.piles")
