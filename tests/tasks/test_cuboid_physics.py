"""Physics sanity of cuboid placement in real MuJoCo (SPEC A1)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pyarrow as pa
import pytest

from stages.tasks.container import Container
from stages.tasks.cuboid.task import CuboidPlacementParams, CuboidScene, sample_scene, simulate_scene
from stages.tasks.physics import PhysicsParams, settle
from stages.tasks.placement_features import placement_features

pytestmark = pytest.mark.sim

PHYSICS = PhysicsParams()
BIG = Container(x_m=0.3, y_m=-0.2, yaw_rad=0.4, inner_x_m=0.8, inner_y_m=0.7, height_m=0.3, wall_m=0.02)


def _drop(sizes, offsets, euler=None, container=BIG):
    sizes = np.asarray(sizes, float)
    scene = CuboidScene(container, np.ones(3), sizes, np.asarray(offsets, float),
                        np.zeros_like(sizes) if euler is None else np.asarray(euler, float), 0.05)
    result = simulate_scene(scene, PHYSICS)
    episodes = pa.Table.from_pylist([{**result.episode, "seed": 0, "episode_seed": 0}])
    return result, placement_features(episodes, pa.Table.from_pylist(result.objects), 2e-3)


def test_small_cuboid_over_the_middle_succeeds():
    result, features = _drop([[0.1, 0.12, 0.08]], [[0.0, 0.0]], [[0.3, 0.2, 0.1]])
    assert result.episode["status"] == "ok"
    row = features.to_pylist()[0]
    assert row["success"] is True
    assert abs(row["rel_x"]) < 0.5 and abs(row["rel_y"]) < 0.5
    assert row["max_vertex_z_above_rim_m"] < 0
    assert row["container_contacts"] >= 1 and row["ground_contact"] == 0


def test_cuboid_far_outside_fails_and_rests_on_the_ground():
    result, features = _drop([[0.15, 0.1, 0.2]], [[1.2, 0.9]], [[0.5, 1.0, 0.2]])
    row, obj = features.to_pylist()[0], result.objects[0]
    assert result.episode["status"] == "ok"
    assert row["success"] is False and row["rel_xy_max"] > 1.5
    assert obj["ground_contact"] and obj["container_contacts"] == 0
    assert row["min_vertex_z_m"] < 5e-3
    assert row["tilt_deg"] < 2.0  # a cuboid on flat ground lies on a face


def test_cuboid_across_a_wall_fails():
    # A long bar released level across the +x wall (container yaw 0 for clear geometry).
    box = Container(0.0, 0.0, 0.0, 0.5, 0.5, 0.2, 0.02)
    result, features = _drop([[0.3, 0.1, 0.1]], [[0.26, 0.0]], container=box)
    row = features.to_pylist()[0]
    assert result.episode["status"] == "ok"
    assert row["success"] is False
    assert 0.0 < row["vertices_inside_xy"] < 1.0
    assert result.objects[0]["container_contacts"] >= 1


def test_overlapping_releases_are_rectified():
    result, _ = _drop([[0.2, 0.2, 0.2], [0.2, 0.2, 0.2]], [[0.0, 0.0], [0.05, 0.0]])
    lifts = [o["rectified_lift_m"] for o in result.objects]
    assert lifts[0] == 0.0 and lifts[1] > 0.1
    assert result.objects[1]["drop_z_m"] - result.objects[0]["drop_z_m"] >= 2 * math.sqrt(3) * 0.1


def test_sampling_follows_spec_a1():
    params = CuboidPlacementParams()
    rng = np.random.default_rng(7)
    scenes = [sample_scene(params, rng) for _ in range(400)]
    counts = np.array([len(s.sizes) for s in scenes])
    sizes = np.concatenate([s.sizes for s in scenes])
    offsets = np.concatenate([s.offsets for s in scenes])
    euler = np.concatenate([s.euler for s in scenes])
    scales = np.stack([s.scale for s in scenes])
    assert set(counts) == {1, 2, 3, 4, 5}
    assert sizes.min() >= 0.1 and sizes.max() <= 0.3
    assert np.abs(offsets).max() <= 2 * 0.5 and np.abs(offsets).max() > 0.9
    assert euler.min() >= 0 and euler.max() <= math.pi
    assert scales.min() >= 0.7 and scales.max() <= 1.3
    assert all(abs(s.container.x_m) <= 2.0 and -math.pi <= s.container.yaw_rad < math.pi for s in scenes)


def test_settle_reports_divergence_and_timeout(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT beside the process on a NaN
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="plane" size="5 5 .1"/>'
        '<body name="b" pos="0 0 1"><freejoint/><geom type="box" size=".1 .1 .1"/></body></worldbody></mujoco>'
    )
    body = [model.body("b").id]
    data = mujoco.MjData(model)
    data.qvel[0] = np.nan
    assert settle(model, data, body, PHYSICS).status == "diverged"
    data = mujoco.MjData(model)
    assert settle(model, data, body, PhysicsParams(time_limit_s=0.1)).status == "timeout"
    data = mujoco.MjData(model)
    data.qvel[0] = 50.0
    assert settle(model, data, body, PhysicsParams(world_half_extent_m=1.0)).status == "left_world"
    data = mujoco.MjData(model)
    outcome = settle(model, data, body, PHYSICS, min_time_s=0.45)
    assert outcome.status == "ok" and abs(data.qpos[2] - 0.1) < 5e-3
    assert len(outcome.times_s) == len(outcome.poses) and outcome.poses.shape[1:] == (1, 7)
