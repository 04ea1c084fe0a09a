"""The stacking task's corrective actions in real MuJoCo, on hand-built stacks: a box that
fell off beside an intact stack is placed again (``regrasp_and_place``, the task's own
release above the stack as it is), and a knocked-over stack is rebuilt and the box
released afresh (``clear_and_restart``); each with the task's release perturbation shrunk
to nothing, so the outcome is the gentle centred placement's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.errors import ConfigError
from stages.actions import PRIMITIVES
from stages.actions.checks import check_candidates
from stages.actions.trial import judge, run_trial
from stages.tasks import TASKS
from stages.tasks.physics import PhysicsParams
from stages.tasks.stacking.geometry import rest_axis_of
from stages.tasks.stacking.models import stacking_assets
from stages.tasks.stacking.task import StackingParams, StackScene, simulate_scene

pytestmark = pytest.mark.sim
STACKING = TASKS.get("stacking")
PARAMS = StackingParams()
PHYSICS = PhysicsParams()
ASSETS = stacking_assets(PARAMS)
TOLERANCE_M = 2e-3
TWO_FLAT = [("036_wood_block", "flat", (0.0, 0.0), 0.0), ("004_sugar_box", "flat", (0.01, -0.005), 0.2)]
# The release perturbation shrunk to nothing: a centred, untilted, slow release from 1 cm.
GENTLE = PARAMS.model_copy(update={
    "face_weights": (1.0, 0.0, 0.0), "release_offset_fraction": (0.0, 0.0), "release_yaw_rad": (0.0, 0.0),
    "release_tilt_rad": (0.0, 0.0), "release_clearance_m": (0.01, 0.01), "release_down_speed_m_s": (0.0, 0.0),
    "release_side_speed_m_s": (0.0, 0.0)})


def _episode(members, placed, offset=(0.0, 0.0), pitch=0.0, velocity=(0.0, 0.0, 0.0), clearance=0.01):
    """Simulated rows of a stack of ``members`` ``[(asset, face, (du, dv) m, yaw step rad)]`` and a placed box."""
    assets = tuple(ASSETS[m[0]] for m in members) + (ASSETS[placed[0]],)
    axes = tuple(rest_axis_of(ASSETS[m[0]], m[1]) for m in members) + (rest_axis_of(ASSETS[placed[0]], placed[1]),)
    result = simulate_scene(StackScene(assets, axes, (0.4, -0.2), 0.3, np.array([m[2] for m in members], dtype=float),
                                       np.array([m[3] for m in members], dtype=float), offset, 0.0, 0.0, pitch,
                                       clearance, velocity), PARAMS, PHYSICS)
    assert result.episode["status"] == "ok"
    result.episode.update(seed=0, episode_seed=0)
    return result.episode, result.objects


def _trial(episode, objects, name, seed, task_params=GENTLE):
    primitive = PRIMITIVES.get(name)
    return run_trial(STACKING, task_params, PHYSICS, episode, objects, len(objects) - 1, primitive,
                     primitive.params_model(), np.random.Generator(np.random.PCG64(seed)), TOLERANCE_M)


def _moved_m(before: dict, after: dict) -> float:
    return float(np.linalg.norm([after[f"final_com_{k}_m"] - before[f"final_com_{k}_m"] for k in "xyz"]))


def test_a_box_that_fell_off_beside_the_stack_is_placed_again():
    half_v = ASSETS["004_sugar_box"].box_half_extents_m[2]
    episode, objects = _episode(TWO_FLAT, ("008_pudding_box", "flat"), offset=(0.0, 1.5 * half_v))
    before = judge(STACKING, episode, objects, 2, TOLERANCE_M)
    assert not before["success"] and before["stack_intact"] == 1 and before["placed_ground_contact"] == 1
    assert not _trial(episode, objects, "no_action", 0).success
    for name in ("regrasp_and_place", "clear_and_restart"):
        trial = _trial(episode, objects, name, 0)
        assert trial.status == "ok" and trial.success, name
        assert trial.features["stack_intact"] == 1 and abs(trial.features["placed_above_top_m"]) < 3e-3
        assert trial.sampled["offset_u_m"] == trial.sampled["release_vx_m_s"] == 0.0
        assert all(_moved_m(o, n) < 5e-3 for o, n in zip(objects[:2], trial.objects[:2]))  # the stack stayed put


def test_a_knocked_over_stack_is_rebuilt_by_clear_and_restart_only():
    tower = [("003_cracker_box", "upright", (0.0, 0.0), 0.0)] * 4
    episode, objects = _episode(tower, ("036_wood_block", "flat"), offset=(0.02, 0.0), pitch=0.3,
                                velocity=(0.3, 0.0, -1.5), clearance=0.005)
    before = judge(STACKING, episode, objects, 4, TOLERANCE_M)
    assert not before["success"] and before["stack_intact"] == 0
    regrasp = _trial(episode, objects, "regrasp_and_place", 0)
    assert regrasp.status == "ok" and not regrasp.success and regrasp.features["stack_intact"] == 0
    restart = _trial(episode, objects, "clear_and_restart", 0)
    assert restart.status == "ok" and restart.success and restart.features["stack_intact"] == 1
    for row, new in zip(objects[:4], restart.objects[:4]):  # every member back where it stood at the release
        assert np.linalg.norm([new[f"final_com_{k}_m"] - row[f"initial_com_{k}_m"] for k in "xyz"]) < 5e-3


def test_a_fresh_attempt_draws_the_tasks_own_release_perturbation():
    episode, objects = _episode(TWO_FLAT, ("008_pudding_box", "flat"), offset=(0.0, 0.1))
    drawn = [_trial(episode, objects, "clear_and_restart", seed, PARAMS).sampled for seed in range(20)]
    top = ASSETS["004_sugar_box"]
    half = top.box_half_extents_m[[i for i in range(3) if i != objects[1]["rest_axis"]]]
    for d in drawn:
        assert PARAMS.release_clearance_m[0] <= d["clearance_m"] <= PARAMS.release_clearance_m[1]
        assert abs(d["roll_rad"]) <= 0.3 and abs(d["pitch_rad"]) <= 0.3 and abs(d["yaw_rad"]) <= 0.5
        assert abs(d["offset_u_m"]) <= 1.2 * half.max() + 1e-9 and abs(d["offset_v_m"]) <= 1.2 * half.max() + 1e-9
        assert abs(d["stack_top_m"] - episode["stack_height_m"]) < 1e-3
    assert len({d["offset_u_m"] for d in drawn}) == 20 and len({d["rest_axis"] for d in drawn}) > 1  # faces drawn too


def test_stacking_lists_its_primitives_and_a_task_without_the_hooks_cannot():
    check_candidates(STACKING, ["no_action", "regrasp_and_place", "clear_and_restart"], "actions.candidates.stacking")
    with pytest.raises(ConfigError, match="clear_and_restart needs Task.scene_before_release"):
        check_candidates(TASKS.get("cuboid_placement"), ["clear_and_restart"], "actions.candidates.cuboid_placement")
    with pytest.raises(ConfigError, match="clear_and_restart needs Task.release_again"):
        check_candidates(TASKS.get("clutter_placement"), ["clear_and_restart"], "actions.candidates.clutter_placement")
    with pytest.raises(ConfigError, match="regrasp_and_place needs tasks.stacking.orientation_rad"):
        check_candidates(dataclasses.replace(STACKING, release_again=None), ["regrasp_and_place"], "k")
