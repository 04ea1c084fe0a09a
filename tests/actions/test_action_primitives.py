"""The corrective-action primitives in real MuJoCo: every registered primitive keeps the
primitive contract on every task that lists it, and the three cuboid primitives do what
they claim on hand-built scenes (a resting success, a cuboid propped on a wall)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyarrow as pa
import pytest

from pipeline.errors import ConfigError
from pipeline.provenance import Provenance
from pipeline.runner import Shard
from stages.actions import PRIMITIVES
from stages.actions.checks import check_candidates, primitive_params
from stages.actions.scene import action_scene
from stages.actions.trial import judge, run_trial
from stages.modes.params import ActionsParams
from stages.placement.params import SimulateParams
from stages.tasks import TASKS
from stages.tasks.container import Container
from stages.tasks.cuboid.task import CuboidScene, simulate_scene
from stages.tasks.episodes import simulate_shard
from tests.conftest import REPO

PHYSICS = SimulateParams().physics
TOLERANCE_M = 0.002
CUBOID = TASKS.get("cuboid_placement")
STATUSES = {"ok", "timeout", "diverged", "left_world"}
LISTED = [(task, name) for task, names in ActionsParams().candidates.items() for name in names]


def _rng(seed: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(seed))


def _trial(task, episode, objects, name, seed, judged=0, **params):
    primitive = PRIMITIVES.get(name)
    return run_trial(task, task.default_params(), PHYSICS, episode, objects, judged, primitive,
                     primitive.params_model(**params), _rng(seed), TOLERANCE_M)


def _scene(size, offset, euler) -> tuple[dict, list[dict]]:
    """One cuboid dropped into a nominal container at the origin (task rows, as simulate writes them)."""
    container = Container(0.0, 0.0, 0.0, 0.5, 0.5, 0.25, 0.02)
    result = simulate_scene(CuboidScene(container, np.ones(3), np.array([size]), np.array([offset]),
                                        np.array([euler]), 0.05), PHYSICS)
    result.episode.update(seed=0, episode_seed=0)
    return result.episode, result.objects


@pytest.mark.sim
@pytest.mark.parametrize(("task_name", "name"), LISTED)
def test_every_listed_primitive_keeps_the_primitive_contract(task_name, name):
    """On a task's own simulated episodes: a known status, finite draws, the same trial from
    the same seed, the task's own features judging the result, the other rows intact."""
    task = TASKS.get(task_name)
    primitive = PRIMITIVES.get(name)
    assert primitive.params_model().cost_s >= 0.0
    assert primitive.missing(task) == []
    episode, rows = next(_episodes(task_name))
    judged = _judged(task, episode, rows)
    first, again = (_trial(task, episode, rows, name, 7, judged=judged) for _ in range(2))
    assert first.status in STATUSES
    assert all(math.isfinite(v) for v in first.sampled.values())
    assert (first.status, first.success, first.sampled, first.objects) == (again.status, again.success, again.sampled, again.objects)
    if first.status == "ok":
        assert first.features == judge(task, episode, first.objects, judged, TOLERANCE_M)
        assert [o["object"] for o in first.objects] == [o["object"] for o in rows]
        kept = [c for c in rows[0] if not c.startswith(("final_", "supported_by_")) and not c.endswith("_contacts")
                and c not in ("ground_contact", "support_contact")]
        assert [[o[c] for c in kept] for o in first.objects] == [[r[c] for c in kept] for r in rows]  # NaN is NaN in lists


def _judged(task, episode: dict, rows: list[dict]) -> int:
    """Index of the first object the task's features judge (stacking: the placed box, the last)."""
    episodes = pa.Table.from_pylist([episode]).select(task.episode_schema.column_names()).cast(task.episode_schema.arrow())
    table = pa.Table.from_pylist(rows).select(task.object_schema.column_names()).cast(task.object_schema.arrow())
    judged = task.extract_features(episodes, table, TOLERANCE_M).column("object")[0].as_py()
    return [r["object"] for r in rows].index(judged)


def _episodes(task_name: str, n: int = 2):
    task = TASKS.get(task_name)
    params = task.default_params().model_copy(update={"episodes": n})
    if "assets_dir" in type(params).model_fields:
        params = params.model_copy(update={"assets_dir": str(REPO / "assets" / "ycb")})
    episodes, objects, _ = simulate_shard(Shard(0, 0, n), task_name, params, 0, SimulateParams().physics, Provenance("", 0, "simulate", "t"))
    for episode in episodes.to_pylist():
        if episode["status"] == "ok":
            yield episode, sorted((o for o in objects.to_pylist() if o["episode"] == episode["episode"]), key=lambda o: o["object"])


@pytest.mark.sim
@pytest.mark.parametrize("task_name", sorted({task for task, _ in LISTED}))
def test_rest_rows_of_a_rebuilt_scene_are_the_rows_simulate_wrote(task_name):
    """A task that lists primitives tabulates a scene at rest as simulate did: the same poses,
    contacts and supports from the rebuilt final scene (speeds: the rebuilt scene is still)."""
    task = TASKS.get(task_name)
    for episode, rows in _episodes(task_name, 3):
        model, data = task.final_scene(episode, rows, PHYSICS)
        again = task.rest_rows(model, data, rows)
        for row, new in zip(rows, again):
            moving = {"final_speed_m_s", "final_angular_speed_rad_s"}
            assert {k: v for k, v in new.items() if k not in moving} == {k: v for k, v in row.items() if k not in moving}


@pytest.mark.sim
def test_no_action_leaves_a_resting_success_a_success():
    episode, objects = _scene([0.15, 0.12, 0.1], [0.0, 0.0], [0.0, 0.0, 0.3])
    assert judge(CUBOID, episode, objects, 0, TOLERANCE_M)["success"]
    trial = _trial(CUBOID, episode, objects, "no_action", 0)
    assert trial.status == "ok" and trial.success and trial.sampled == {}
    moved = np.hypot(trial.objects[0]["final_x_m"] - objects[0]["final_x_m"], trial.objects[0]["final_y_m"] - objects[0]["final_y_m"])
    assert moved < 1e-3


# A 0.35 m cuboid dropped pitched near a wall comes to rest on the floor leaning on the
# wall, its top above the rim: the thesis's "object on edge".
PROPPED = ([0.1, 0.1, 0.35], [0.15, 0.0], [0.0, 0.7, 0.0])


@pytest.mark.sim
def test_push_towards_centre_pushes_a_cuboid_propped_on_a_wall_in():
    episode, objects = _scene(*PROPPED)
    before = judge(CUBOID, episode, objects, 0, TOLERANCE_M)
    assert not before["success"] and before["vertices_inside_xy"] == 1.0 and before["max_vertex_z_above_rim_m"] > 0.02
    assert before["container_contacts"] >= 2 and before["tilt_deg"] > 20  # floor and a wall
    assert not _trial(CUBOID, episode, objects, "no_action", 0).success
    push = _trial(CUBOID, episode, objects, "push_towards_centre", 0)
    assert push.status == "ok" and push.success
    assert push.features["max_vertex_z_above_rim_m"] < 0.0
    assert abs(push.features["rel_x"]) < abs(before["rel_x"])  # towards the centre


@pytest.mark.sim
def test_a_push_of_zero_distance_is_no_action():
    episode, objects = _scene(*PROPPED)
    zero = _trial(CUBOID, episode, objects, "push_towards_centre", 3, distance_fraction=0.0, distance_noise_m=0.0)
    still = _trial(CUBOID, episode, objects, "no_action", 3)
    assert zero.sampled["distance_m"] == 0.0
    # The pad's approach lets simulated time pass, over which the soft contacts creep a little.
    _assert_same_outcome(zero, still, tilt_deg=0.1)


def _assert_same_outcome(trial, reference, tilt_deg: float) -> None:
    """``trial`` left the object where ``reference`` did: both failures, the same pose within
    1 mm and ``tilt_deg``, the same contacts."""
    assert trial.success == reference.success is False
    for key, tolerance in (("rel_x", 1e-3), ("rel_y", 1e-3), ("rel_z", 1e-3), ("tilt_deg", tilt_deg),
                           ("container_contacts", 0), ("ground_contact", 0)):
        assert trial.features[key] == pytest.approx(reference.features[key], abs=tolerance), key


@pytest.mark.sim
def test_press_down_lowers_the_raised_end_of_a_cuboid_propped_on_a_wall():
    episode, objects = _scene(*PROPPED)
    press = _trial(CUBOID, episode, objects, "press_down", 0, direction_noise_rad=0.0, depth_noise_m=0.0,
                   contact_noise_m=0.0)
    assert press.status == "ok" and press.success and press.features["max_vertex_z_above_rim_m"] < 0.0
    rim = episode["container_floor_z_m"] + episode["container_height_m"]
    assert press.sampled["depth_m"] == pytest.approx(press.sampled["contact_z_m"] - rim + 0.02)


@pytest.mark.sim
def test_a_press_of_zero_depth_is_no_action():
    episode, objects = _scene(*PROPPED)
    zero = _trial(CUBOID, episode, objects, "press_down", 3, below_rim_m=-1.0, depth_noise_m=0.0)
    still = _trial(CUBOID, episode, objects, "no_action", 3)
    assert zero.sampled["depth_m"] == 0.0
    # The pad's approach ends touching the top corner, and the contacts creep meanwhile.
    _assert_same_outcome(zero, still, tilt_deg=0.5)


@pytest.mark.sim
def test_regrasp_and_place_releases_the_object_above_the_container_and_leaves_the_others():
    container = Container(0.0, 0.0, 0.0, 0.5, 0.5, 0.25, 0.02)
    result = simulate_scene(CuboidScene(container, np.ones(3), np.array([[0.12, 0.1, 0.1], [0.1, 0.1, 0.1]]),
                                        np.array([[0.6, 0.0], [-0.1, 0.1]]), np.zeros((2, 3)), 0.05), PHYSICS)
    result.episode.update(seed=0, episode_seed=0)
    episode, objects = result.episode, result.objects
    assert judge(CUBOID, episode, objects, 0, TOLERANCE_M)["ground_contact"] == 1  # fell outside
    trial = _trial(CUBOID, episode, objects, "regrasp_and_place", 1, aim_noise_m=0.0)
    assert trial.status == "ok" and trial.success
    assert trial.sampled["aim_x_m"] == 0.0 and trial.sampled["release_z_m"] > episode["container_floor_z_m"] + 0.25
    other = trial.objects[1]
    assert np.hypot(other["final_x_m"] - objects[1]["final_x_m"], other["final_y_m"] - objects[1]["final_y_m"]) < 0.05


@pytest.mark.sim
def test_the_pusher_scene_is_the_tasks_scene_plus_one_body():
    episode, objects = _scene(*PROPPED)
    plain = action_scene(CUBOID, CUBOID.default_params(), PHYSICS, episode, objects, 0)
    pushed = action_scene(CUBOID, CUBOID.default_params(), PHYSICS, episode, objects, 0, pusher=True)
    assert pushed.model.nbody == plain.model.nbody + 1 and pushed.pusher == 0 and plain.pusher is None
    n = plain.model.ngeom
    for name in ("geom_size", "geom_pos", "geom_quat", "geom_friction", "geom_type", "geom_bodyid", "geom_contype"):
        assert np.array_equal(getattr(pushed.model, name)[:n], getattr(plain.model, name)), name
    assert np.array_equal(pushed.model.body_mass[: plain.model.nbody], plain.model.body_mass)
    assert pushed.model.opt.timestep == plain.model.opt.timestep
    assert np.array_equal(pushed.data.qpos, plain.data.qpos)
    assert np.array_equal(pushed.data.xpos[: plain.model.nbody], plain.data.xpos)


def test_candidates_and_primitive_params_are_checked_against_the_registry():
    with pytest.raises(ConfigError, match=r"actions.candidates.cuboid_placement: unknown primitive 'push'.*no_action"):
        check_candidates(CUBOID, ["push"], "actions.candidates.cuboid_placement")
    with pytest.raises(ConfigError, match="listed twice"):
        check_candidates(CUBOID, ["no_action", "no_action"], "actions.candidates.cuboid_placement")
    with pytest.raises(ConfigError, match="needs a pusher"):
        check_candidates(dataclasses.replace(CUBOID, final_spec=None), ["push_towards_centre"], "k")
    with pytest.raises(ValueError, match="actions.candidates.cuboid_placment: unknown task"):
        ActionsParams(candidates={"cuboid_placment": ["no_action"]})
    with pytest.raises(ConfigError, match=r"actions.primitives.regrasp_and_place.aim_noise_m = -1"):
        primitive_params({"regrasp_and_place": {"aim_noise_m": -1}})
    with pytest.raises(ConfigError, match=r"actions.primitives.no_action.speed: unknown key"):
        primitive_params({"no_action": {"speed": 1}})
    with pytest.raises(ConfigError, match=r"actions.primitives.shove: unknown primitive"):
        primitive_params({"shove": {}})
    resolved = primitive_params({"push_towards_centre": {"cost_s": 2.5}})
    assert resolved["push_towards_centre"].cost_s == 2.5 and resolved["no_action"] == PRIMITIVES.get("no_action").params_model()
