"""The clutter_placement task (SPEC A2): physics sanity, determinism, the success rule, bad input, stages."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from pipeline.artefacts import table_digest
from pipeline.errors import ConfigError, InputError
from pipeline.params import validate
from pipeline.paths import TaskPaths
from pipeline.runner import episode_rng
from stages.depth.raycast import geom_labels
from stages.tasks import TASKS
from stages.tasks.clutter import models as clutter_models
from stages.tasks.clutter import task as cp
from stages.tasks.clutter.scene import YCB_BIN
from stages.tasks.container import CONTAINER_PARTS, Container
from stages.tasks.physics import PhysicsParams
from tests.conftest import REPO, write_params

pytestmark = pytest.mark.sim

TASK = "clutter_placement"
PHYSICS = PhysicsParams()
ASSETS = str(REPO / "assets" / "ycb")  # absolute: the tests do not depend on the working directory


def _params(**overrides) -> cp.ClutterPlacementParams:
    return cp.ClutterPlacementParams(assets_dir=ASSETS, **overrides)


def _scene(offset_xy=(0.0, 0.0), euler=(math.pi / 2, 0.0, 0.0), scale=(1.0, 1.0, 1.0), clutter=(), clutter_offsets=(),
           ) -> cp.ClutterScene:
    """A hand-built scene: the bin at (0.3, -0.2) yawed 0.4 rad, the bottle lying (default) above ``offset_xy``."""
    nominal = YCB_BIN
    container = Container(0.3, -0.2, 0.4, nominal.inner_x_m * scale[0], nominal.inner_y_m * scale[1],
                          nominal.height_m * scale[2], nominal.wall_m)
    offsets = np.array([offset_xy, *clutter_offsets], dtype=float).reshape(-1, 2)
    eulers = np.array([euler, *[(0.0, 0.0, 0.0)] * len(clutter)], dtype=float).reshape(-1, 3)
    return cp.ClutterScene(container, np.array(scale), tuple(clutter), offsets, eulers)


def _features(result) -> dict:
    episodes = pa.Table.from_pylist([result.episode])
    objects = pa.Table.from_pylist(result.objects)
    table = cp.clutter_features(episodes, objects, 0.002)
    assert table.num_rows == 1
    return {name: table.column(name)[0].as_py() for name in table.column_names}


# --- physics -------------------------------------------------------------------------


@pytest.mark.parametrize("scale", [(1.0, 1.0, 1.0), (0.7, 0.7, 0.7)])
def test_bottle_dropped_into_an_empty_bin_succeeds(scale):
    result = cp.simulate_scene(_params(n_clutter=(0, 0)), PHYSICS, _scene(scale=scale))
    assert result.episode["status"] == "ok"
    features = _features(result)
    assert features["success"] and features["support"] == "floor"
    assert features["rel_xy_max"] < 0.9 and features["centroid_above_rim_m"] < -0.05
    assert features["ground_contact"] == 0 and features["tilt_deg"] > 60  # released lying, lands lying


def test_bottle_on_low_clutter_still_succeeds():
    # A foam brick (5 cm) under the drop point: the bottle ends on or beside it, inside.
    p = _params(n_clutter=(1, 1))
    brick = p.clutter_assets.index("061_foam_brick")
    result = cp.simulate_scene(p, PHYSICS, _scene(clutter=(brick,), clutter_offsets=[(0.0, 0.0)]))
    assert result.episode["status"] == "ok" and result.episode["n_clutter"] == 1
    assert [o["role"] for o in result.objects] == ["manipuland", "clutter"]
    assert _features(result)["success"]


def test_bottle_dropped_far_off_lands_outside_and_fails():
    result = cp.simulate_scene(_params(n_clutter=(0, 0)), PHYSICS, _scene(offset_xy=(0.6, 0.0)))
    assert result.episode["status"] == "ok"
    features = _features(result)
    assert not features["success"]
    assert features["rel_xy_max"] > 1.5 and features["ground_contact"] == 1 and features["support"] == "ground"


@pytest.mark.parametrize("sleep_m_s", [0.0, 0.01])  # sleeping skips static bodies: reset must still move the bin
def test_pool_bin_matches_the_rebuilt_scene(sleep_m_s):
    """The pool model's runtime-scaled bin is the bin that final_scene compiles from the rows."""
    p = _params(sleep_tolerance_m_s=sleep_m_s)
    result = cp.simulate_clutter_episode(p, PHYSICS, 3, episode_rng(0, TASK, 3))
    pool = clutter_models.pool_scene(p, PHYSICS)
    container = Container(*(result.episode[k] for k in (
        "container_x_m", "container_y_m", "container_yaw_rad", "container_inner_x_m", "container_inner_y_m",
        "container_height_m", "wall_thickness_m")))
    pool.reset(_scene().container, [])  # another episode's bin first
    mujoco.mj_step(pool.model, pool.data)
    pool.reset(container, [])
    mujoco.mj_kinematics(pool.model, pool.data)
    model, data = cp.final_scene(result.episode, result.objects, PHYSICS)
    for name in CONTAINER_PARTS:
        g_pool, g = pool.model.geom(f"container/{name}").id, model.geom(f"container/{name}").id
        np.testing.assert_allclose(pool.data.geom_xpos[g_pool], data.geom_xpos[g], atol=1e-12)
        np.testing.assert_allclose(pool.data.geom_xmat[g_pool], data.geom_xmat[g], atol=1e-12)
        np.testing.assert_allclose(pool.model.geom_size[g_pool], model.geom_size[g], atol=1e-12)


def test_runtime_bin_scale_moves_its_collisions():
    """A shrunk bin collides where its walls now are, not where the model compiled them (largest scale)."""
    p = _params()
    pool = clutter_models.pool_scene(p, PHYSICS)
    small = _scene(scale=(0.7, 0.7, 0.7)).container
    brick = 1 + p.clutter_assets.index("061_foam_brick")  # small: 5 x 8 x 5 cm
    pool.reset(small, [brick])
    wall_px = pool.model.geom("container/wall_px").id
    c, s = math.cos(small.yaw_rad), math.sin(small.yaw_rad)

    def touches_wall_at(x_local: float) -> bool:
        centroid = np.array([small.x_m + c * x_local, small.y_m + s * x_local, small.floor_z_m + small.height_m / 2])
        pool.place(brick, centroid, np.array([1.0, 0.0, 0.0, 0.0]))
        mujoco.mj_kinematics(pool.model, pool.data)
        mujoco.mj_collision(pool.model, pool.data)
        return any(wall_px in (int(k.geom1), int(k.geom2)) for k in pool.data.contact[: pool.data.ncon])

    compiled_x = 1.3 * YCB_BIN.inner_x_m / 2 + YCB_BIN.wall_m / 2
    assert touches_wall_at(small.inner_x_m / 2 + small.wall_m / 2)
    assert not touches_wall_at(compiled_x)


def test_colliding_only_tests_one_body_against_the_others_for_its_block():
    p = _params()
    pool = clutter_models.pool_scene(p, PHYSICS)
    bin_ = _scene().container
    a, b, c = (1 + p.clutter_assets.index(name) for name in ("003_cracker_box", "004_sugar_box", "061_foam_brick"))
    pool.reset(bin_, [a, b, c])
    for k in (a, b, c):  # all three overlapping on the bin floor
        pool.place(k, np.array([bin_.x_m, bin_.y_m, bin_.floor_z_m + 0.02]), np.array([1.0, 0.0, 0.0, 0.0]))
    before = pool.model.geom_contype.copy(), pool.model.geom_conaffinity.copy()
    with pool.colliding_only(c, [a]):
        mujoco.mj_kinematics(pool.model, pool.data)
        mujoco.mj_collision(pool.model, pool.data)
        pairs = {frozenset(pool.model.geom_bodyid[[k.geom1, k.geom2]]) for k in pool.data.contact[: pool.data.ncon]}
    assert pairs == {frozenset((pool.bodies[a], pool.bodies[c]))}  # not b, not the bin, not the ground
    assert all(np.array_equal(x, y) for x, y in zip(before, (pool.model.geom_contype, pool.model.geom_conaffinity)))


@pytest.mark.parametrize("box_primitives", [True, False])
def test_final_scene_rebuilds_the_rest_pose_with_renderable_names(box_primitives):
    p = _params(box_primitives=box_primitives)
    result = cp.simulate_clutter_episode(p, PHYSICS, 5, episode_rng(0, TASK, 5))
    model, data = cp.final_scene(result.episode, result.objects, PHYSICS)
    geom_labels(model)  # raises on any geom the render could not label
    kinds = {row["asset"]: row["collision"] for row in result.objects}
    assert kinds["006_mustard_bottle"] == "hulls"
    assert ("box" in kinds.values()) == box_primitives  # episode 5 holds a box-like clutter object
    for i, row in enumerate(result.objects):
        names = {model.geom(g).name for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(f"o{i}").id}
        assert names == {f"o{i}/box"} if row["collision"] == "box" else all(n.startswith(f"o{i}/c") for n in names)
    assert {model.body(b).name for b in range(1, model.nbody)} == {"container", *(f"o{i}" for i in range(len(result.objects)))}
    for i, row in enumerate(result.objects):
        np.testing.assert_allclose(data.xpos[model.body(f"o{i}").id], [row["final_x_m"], row["final_y_m"], row["final_z_m"]])
        assert math.isclose(model.body_mass[model.body(f"o{i}").id], row["mass_kg"], rel_tol=1e-9)


def test_render_scene_casts_the_same_frames_as_final_scene():
    """The pooled models of render_scene give final_scene's depth and mask, after the release and before it."""
    from stages.depth.camera import Intrinsics
    from stages.depth.raycast import raycast
    from stages.depth.viewpoint import ViewpointParams, sample_viewpoint
    from stages.tasks.clutter.render import render_scene
    from stages.tasks.physics import pose_at_rest

    p = _params()
    intrinsics = Intrinsics(width=160, height=120, fx=145.0, fy=145.0)
    results = [cp.simulate_clutter_episode(p, PHYSICS, i, episode_rng(0, TASK, i)) for i in range(6)]
    results += results[:2]  # the same kinds again: a cached model, reset and reposed
    for result in results:
        episode, objects = result.episode, result.objects
        centre = np.array([episode["container_x_m"], episode["container_y_m"], episode["container_height_m"] / 2])
        view = sample_viewpoint(ViewpointParams(), centre, episode["container_yaw_rad"], episode_rng(1, "view", episode["episode"]))
        model, data = cp.final_scene(episode, objects, PHYSICS)
        scene = render_scene(episode, objects, PHYSICS)
        before = TASKS.get(TASK).scene_before_release(objects)
        for rows in (objects, before):
            pose_at_rest(model, data, rows)
            scene.pose(rows)
            expected = raycast(model, data, view.pose, intrinsics, labels=geom_labels(model))
            got = raycast(scene.model, scene.data, view.pose, intrinsics, labels=scene.labels)
            np.testing.assert_array_equal(got.depth_m, expected.depth_m)
            np.testing.assert_array_equal(got.mask, expected.mask)
        assert len(np.unique(expected.mask)) >= 3  # the view holds ground, bin and objects


# --- determinism ---------------------------------------------------------------------


def _same(a, b) -> bool:
    return json.dumps(a, sort_keys=True, default=float) == json.dumps(b, sort_keys=True, default=float)


@pytest.mark.parametrize("sleep_m_s", [0.0, 0.01])  # sleeping: the bin must move with every episode
def test_an_episode_does_not_depend_on_what_ran_before(sleep_m_s):
    p = _params(sleep_tolerance_m_s=sleep_m_s)
    run = lambda e: cp.simulate_clutter_episode(p, PHYSICS, e, episode_rng(0, TASK, e))  # noqa: E731
    clutter_models._pool_scene.cache_clear()
    alone = run(11)
    for e in range(4):
        run(e)
    after = run(11)
    assert _same(alone.episode, after.episode) and _same(alone.objects, after.objects)
    assert alone.trajectory_poses.tobytes() == after.trajectory_poses.tobytes()
    assert alone.trajectory_times_s.tobytes() == after.trajectory_times_s.tobytes()


# --- features and the success rule ---------------------------------------------------


def _hand_built_tables(centroids_local: list[tuple[float, float, float]], supports: list[str]) -> tuple[pa.Table, pa.Table]:
    """Episodes with the bin at (1, 2) yawed 90 deg, inner 0.4 x 0.3 x 0.14 m, floor at 0.01 m; one object each.

    The object's body is unrotated and its centroid sits ``(0.01, 0.02, 0.05)`` from its
    origin, so the origin is placed to put the centroid at the given container-frame point.
    """
    episodes, objects = [], []
    centroid_body = np.array([0.01, 0.02, 0.05])
    for e, ((x, y, z), support) in enumerate(zip(centroids_local, supports)):
        episodes.append({
            "episode": e, "status": "ok", "container_x_m": 1.0, "container_y_m": 2.0, "container_yaw_rad": math.pi / 2,
            "container_inner_x_m": 0.4, "container_inner_y_m": 0.3, "container_height_m": 0.14,
            "container_floor_z_m": 0.01,
        })
        world = np.array([1.0 - y, 2.0 + x, 0.01 + z])  # container x is world y after a 90 deg yaw
        origin = world - centroid_body
        objects.append({
            "episode": e, "object": 0, "final_x_m": origin[0], "final_y_m": origin[1], "final_z_m": origin[2],
            "final_qw": 1.0, "final_qx": 0.0, "final_qy": 0.0, "final_qz": 0.0,
            "centroid_x_m": 0.01, "centroid_y_m": 0.02, "centroid_z_m": 0.05,
            "container_contacts": 1, "object_contacts": 0, "ground_contact": support == "ground",
            **{f"supported_by_{s}": s == support for s in ("floor", "wall", "object", "ground")},
        })
        # A clutter row, which the features must ignore.
        objects.append({**objects[-1], "object": 1, "final_z_m": 5.0})
    return pa.Table.from_pylist(episodes), pa.Table.from_pylist(objects)


def test_success_is_the_centroid_inside_the_inner_bounds():
    cases = [
        ((0.0, 0.0, 0.03), "floor", True),  # on the floor, centred
        ((0.199, 0.0, 0.03), "floor", True),  # within the half-length 0.2
        ((0.0, 0.16, 0.03), "ground", False),  # beyond the half-width 0.15
        ((0.05, 0.0, 0.15), "object", False),  # held 1 cm above the rim by clutter
        ((0.05, 0.0, 0.141), "wall", True),  # 1 mm above the rim: within the 2 mm tolerance
    ]
    episodes, objects = _hand_built_tables([c[0] for c in cases], [c[1] for c in cases])
    table = cp.clutter_features(episodes, objects, 0.002)
    assert table.schema.names == cp.CLUTTER_FEATURES_V1.column_names()
    got = table.to_pylist()
    assert [r["success"] for r in got] == [c[2] for c in cases]
    assert [r["placement"] for r in got] == [f"e{e}/o0" for e in range(len(cases))]
    assert got[1]["rel_x"] == pytest.approx(0.995) and got[2]["rel_y"] == pytest.approx(0.16 / 0.15)
    assert got[2]["rel_xy_max"] == pytest.approx(0.16 / 0.15)
    assert got[3]["centroid_above_rim_m"] == pytest.approx(0.01) and got[3]["rel_z"] == pytest.approx(0.15 / 0.14)
    assert [r["support"] for r in got] == ["floor", "floor", "ground", "clutter", "rim"]
    assert got[3]["support_clutter"] == 1 and got[3]["support_floor"] == 0 and got[2]["ground_contact"] == 1
    assert all(r["tilt_deg"] == pytest.approx(0.0) for r in got)


def test_mode_features_are_numeric_finite_columns_with_words():
    task = TASKS.get(TASK)
    names = set(cp.CLUTTER_FEATURES_V1.column_names())
    assert set(task.mode_features) <= names and set(task.feature_words) <= set(task.mode_features)
    assert list(task.feature_words)[:2] == ["rel_xy_max", "centroid_above_rim_m"]
    result = cp.simulate_clutter_episode(_params(), PHYSICS, 2, episode_rng(0, TASK, 2))
    features = _features(result)
    assert all(isinstance(features[n], (int, float)) and math.isfinite(features[n]) for n in task.mode_features)


# --- bad input -----------------------------------------------------------------------


def test_missing_assets_dir_names_the_key(tmp_path):
    p = cp.ClutterPlacementParams(assets_dir=str(tmp_path / "nowhere"))
    with pytest.raises(InputError, match=r"tasks\.clutter_placement\.assets_dir: .*does not exist"):
        cp.simulate_clutter_episode(p, PHYSICS, 0, episode_rng(0, TASK, 0))


def test_unknown_object_names_the_key():
    p = _params(clutter_assets=("003_cracker_box", "004_sugar_box", "999_teapot"), n_clutter=(1, 3))
    with pytest.raises(InputError, match=r"clutter_assets\[2\]: '999_teapot'.*missing.*found: 003_cracker_box"):
        cp.scene_shapes(p)


def test_zero_mass_asset_is_refused(tmp_path):
    assets = tmp_path / "ycb"
    for name in ("006_mustard_bottle", "004_sugar_box", "061_foam_brick"):
        shutil.copytree(REPO / "assets" / "ycb" / name, assets / name)
    meta_path = assets / "004_sugar_box" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "mass_kg": 0.0}))
    p = cp.ClutterPlacementParams(assets_dir=str(assets), clutter_assets=("061_foam_brick", "004_sugar_box"),
                                  n_clutter=(1, 2))
    with pytest.raises(InputError, match=r"clutter_assets\[1\]: '004_sugar_box'.*mass_kg: expected a positive mass"):
        cp.scene_shapes(p)


@pytest.mark.parametrize(("raw", "expected"), [
    ({"clutter_assets": ["003_cracker_box", "003_cracker_box", "004_sugar_box"]}, "repeated ['003_cracker_box']"),
    ({"clutter_assets": ["003_cracker_box"], "n_clutter": [1, 2]}, "n_clutter max 2 is above the 1 clutter_assets"),
    ({"clutter_assets": ["006_mustard_bottle", "003_cracker_box"], "n_clutter": [1, 2]}, "also in clutter_assets"),
    ({"n_clutter": [4, 2]}, "min 4 is above max 2"),
])
def test_bad_params_are_refused_before_any_work(raw, expected):
    with pytest.raises(ConfigError, match=re.escape(expected)):
        validate(cp.ClutterPlacementParams, raw, "tasks.clutter_placement")


# --- the stages ----------------------------------------------------------------------


def _tiny_root(root: Path, **task) -> Path:
    write_params(root)
    path = root / "params.yaml"
    params = yaml.safe_load(path.read_text())
    params["tasks"][TASK] = {"episodes": 10, "assets_dir": ASSETS, **task}
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return root


def _digests(root: Path) -> dict[str, str]:
    paths = TaskPaths(root, TASK)
    return {p.name: table_digest(pq.read_table(p)) for p in (paths.episodes_table, paths.objects_table, paths.features)}


@pytest.mark.slow  # starts a dask LocalCluster
def test_simulate_and_features_stages(tmp_path, outcome):
    roots = [_tiny_root(tmp_path / name) for name in ("a", "b")]
    # In this process in shards of 8, then on two dask worker processes in shards of 3.
    for root, workers, shard in zip(roots, ("0", "2"), ("8", "3")):
        assert outcome("run", "simulate", "--task", TASK, "--root", root, "--workers", workers,
                       "--set", f"simulate.shard_episodes={shard}") == 0
        assert outcome("run", "features", "--task", TASK, "--root", root) == 0
    assert _digests(roots[0]) == _digests(roots[1])  # neither workers nor shards change a byte
    paths = TaskPaths(roots[0], TASK)
    episodes, objects = pq.read_table(paths.episodes_table), pq.read_table(paths.objects_table)
    features = pq.read_table(paths.features)
    assert episodes.num_rows == 10 and objects.num_rows == sum(episodes.column("n_objects").to_pylist())
    assert set(objects.filter(pa.compute.equal(objects.column("object"), 0)).column("asset").to_pylist()) == {"006_mustard_bottle"}
    ok = episodes.column("status").to_pylist().count("ok")
    assert features.num_rows == ok >= 9
    assert sorted(p.name for p in paths.episodes_dir.glob("shard-*.mcap")) == ["shard-00000.mcap", "shard-00001.mcap"]


def test_simulate_stage_reports_a_missing_asset_folder(tmp_path, outcome, capsys):
    root = _tiny_root(tmp_path, assets_dir=str(tmp_path / "nowhere"))
    assert outcome("run", "simulate", "--task", TASK, "--root", root, "--workers", "0") != 0
    assert "tasks.clutter_placement.assets_dir" in capsys.readouterr().err
