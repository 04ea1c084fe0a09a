"""Task ``stacking`` (SPEC A3): outcomes of hand-built scenes, determinism, features, bad input, stages."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import yaml

import stages.tasks.stacking.models as stacking_models
import stages.tasks.stacking.task as stacking
from pipeline.artefacts import table_digest
from pipeline.errors import ConfigError, InputError
from pipeline.paths import TaskPaths
from pipeline.runner import episode_rng
from schemas.stacking import STACK_EPISODES_V1, STACK_FEATURES_V1, STACK_OBJECTS_V1, STACKING_STATUSES
from stages.catalogue import load_project_params
from stages.depth.raycast import geom_labels
from stages.tasks import TASKS
from stages.tasks.physics import PhysicsParams
from stages.tasks.stacking.geometry import rest_axis_of
from stages.tasks.stacking.task import StackingParams, StackScene, simulate_scene, stacking_features
from stages.tasks.ycb import load_asset
from tests.conftest import write_params

pytestmark = pytest.mark.sim
PARAMS = StackingParams()
PHYSICS = PhysicsParams()
ASSETS = stacking.stacking_assets(PARAMS)
TOLERANCE_M = 2e-3


def scene(members, placed, offset=(0.0, 0.0), clearance=0.01, roll=0.0, pitch=0.0, yaw=0.0,
          velocity=(0.0, 0.0, 0.0), base_yaw=0.3) -> StackScene:
    """A scene from explicit values: members ``[(asset, face, (du, dv) m, yaw step rad)]`` bottom-up."""
    assets = tuple(ASSETS[m[0]] for m in members) + (ASSETS[placed[0]],)
    axes = tuple(rest_axis_of(ASSETS[m[0]], m[1]) for m in members) + (rest_axis_of(ASSETS[placed[0]], placed[1]),)
    return StackScene(assets, axes, (0.4, -0.2), base_yaw, np.array([m[2] for m in members], dtype=float),
                      np.array([m[3] for m in members], dtype=float), offset, yaw, roll, pitch, clearance, velocity)


def features_of(result) -> dict:
    rows = stacking_features(pa.Table.from_pylist([result.episode]), pa.Table.from_pylist(result.objects), TOLERANCE_M)
    assert rows.num_rows == 1
    return rows.to_pylist()[0]


TWO_FLAT = [("036_wood_block", "flat", (0.0, 0.0), 0.0), ("004_sugar_box", "flat", (0.01, -0.005), 0.2)]


def test_gentle_centred_placement_succeeds():
    result = simulate_scene(scene(TWO_FLAT, ("008_pudding_box", "flat"), clearance=0.01), PARAMS, PHYSICS)
    assert result.episode["status"] == "ok"
    f = features_of(result)
    assert f["success"] and f["stack_intact"] == 1 and f["ground_contacts"] == 1
    assert abs(f["placed_above_top_m"]) < 3e-3 and abs(f["height_change_sum_m"]) < 5e-3
    placed = result.objects[-1]
    assert placed["role"] == "placed" and placed["support_contact"] and placed["object_contacts"] == 1


def test_far_release_falls_off_beside_the_intact_stack():
    # The pudding box's centre 1.5 top-face half widths off: nothing holds it up.
    half_v = ASSETS["004_sugar_box"].box_half_extents_m[2]
    result = simulate_scene(scene(TWO_FLAT, ("008_pudding_box", "flat"), offset=(0.0, 1.5 * half_v)), PARAMS, PHYSICS)
    f = features_of(result)
    assert not f["success"] and f["stack_intact"] == 1 and f["placed_ground_contact"] == 1
    assert f["ground_contacts"] == 2 and f["placed_above_top_m"] < -0.05
    assert -result.episode["stack_height_m"] - 0.01 < f["height_change_sum_m"] < -0.05  # only the placed box came down


def test_hard_low_tilted_release_knocks_a_tall_stack_over():
    tower = [("003_cracker_box", "upright", (0.0, 0.0), 0.0)] * 4
    hard = scene(tower, ("036_wood_block", "flat"), offset=(0.02, 0.0), clearance=0.005, pitch=0.3,
                 velocity=(0.3, 0.0, -1.5))
    f = features_of(simulate_scene(hard, PARAMS, PHYSICS))
    assert not f["success"] and f["stack_intact"] == 0 and f["stack_displaced"] >= 3
    assert f["ground_contacts"] >= 4 and f["stack_monotonic"] == 0 and f["height_change_sum_m"] < -1.0


def test_unstable_stack_is_an_episode_status_not_an_error(monkeypatch):
    # A cracker box centred 6 cm beyond a foam brick's edge tips before any release.
    overhang = [("061_foam_brick", "flat", (0.0, 0.0), 0.0), ("003_cracker_box", "flat", (0.09, 0.0), 0.0)]
    result = simulate_scene(scene(overhang, ("009_gelatin_box", "flat")), PARAMS, PHYSICS)
    assert result.episode["status"] == "stack_collapsed"
    assert math.isnan(result.objects[-1]["final_x_m"]) and len(result.trajectory_poses[0]) == 3
    # Overlapping boxes (impossible for sampled stacks: each lies on the one below) are one too.
    real = stacking.nominal_stack
    monkeypatch.setattr(stacking, "nominal_stack", lambda s: (real(s)[0] - [[0, 0, 0], [0, 0, 0.02]], real(s)[1]))
    result = simulate_scene(scene(TWO_FLAT, ("009_gelatin_box", "flat")), PARAMS, PHYSICS)
    assert result.episode["status"] == "stack_overlap" and result.episode["status"] in STACKING_STATUSES
    tables = pa.Table.from_pylist([result.episode]), pa.Table.from_pylist(result.objects)
    assert stacking_features(*tables, 0.0).num_rows == 0


def _episode(k: int, params=PARAMS) -> tuple:
    r = TASKS.get("stacking").simulate_episode(params, PHYSICS, k, episode_rng(7, "stacking", k))
    return r.episode, r.objects, r.trajectory_times_s, r.trajectory_poses


def _same(a, b) -> bool:
    return json.dumps(a[:2], sort_keys=True) == json.dumps(b[:2], sort_keys=True) and all(
        np.array_equal(x, y, equal_nan=True) for x, y in zip(a[2:], b[2:]))


@pytest.mark.parametrize("sleep_m_s", [0.0, 0.005])
def test_episode_bytes_do_not_depend_on_what_ran_before(sleep_m_s):
    params = PARAMS.model_copy(update={"sleep_tolerance_m_s": sleep_m_s})
    stacking_models.compiled_scene.cache_clear()
    alone = [_episode(k, params) for k in (3, 11)]
    for k in range(12):  # warm the model cache, including the tuples of episodes 3 and 11
        _episode(k, params)
    assert _same(_episode(3, params), alone[0]) and _same(_episode(11, params), alone[1])
    assert not _same(_episode(4, params), alone[0])  # another episode is another sample


def _rows(episode: int, boxes: list[tuple], stack_height: float) -> tuple[dict, list[dict]]:
    """Hand-made table rows of axis-aligned boxes whose body frame is the box frame.

    ``boxes``: (half extents, initial centre, final centre, touches ground, object contacts, support contact).
    """
    n = len(boxes) - 1
    episode_row = {"episode": episode, "status": "ok", "n_stack": n, "stack_height_m": stack_height}
    rows = []
    for i, (half, start, end, ground, contacts, support) in enumerate(boxes):
        row = {"episode": episode, "object": i, "role": "placed" if i == n else "stack", "rest_axis": 2,
               "ground_contact": ground, "object_contacts": contacts, "support_contact": support}
        row.update({f"box_half_{k}_m": h for k, h in zip("xyz", half)})
        row.update({"box_qw": 1.0, "box_qx": 0.0, "box_qy": 0.0, "box_qz": 0.0,
                    "final_qw": 1.0, "final_qx": 0.0, "final_qy": 0.0, "final_qz": 0.0})
        row.update({f"initial_com_{k}_m": v for k, v in zip("xyz", start)})
        row.update({f"final_com_{k}_m": v for k, v in zip("xyz", end)})
        rows.append(row)
    return episode_row, rows


def test_features_of_hand_built_outcomes():
    half = (0.1, 0.05, 0.02)
    # e0: two boxes stacked, the placed one centred on top: a success.
    e0 = _rows(0, [(half, (0, 0, 0.02), (0, 0, 0.02), True, 1, False),
                   (half, (0, 0, 0.06), (0, 0, 0.06), False, 2, True),
                   (half, (0, 0, 0.12), (0.05, 0, 0.10), False, 1, True)], stack_height=0.08)
    # e1: the placed box lies on the ground 0.3 m off in x and 0.4 m in y, the stack stands.
    e1 = _rows(1, [(half, (0, 0, 0.02), (0, 0, 0.02), True, 1, False),
                   (half, (0, 0, 0.06), (0, 0, 0.06), False, 1, True),
                   (half, (0, 0, 0.12), (0.3, 0.4, 0.02), True, 0, False)], stack_height=0.08)
    # e2: the top member knocked down beside the base, the placed box on the base.
    e2 = _rows(2, [(half, (0, 0, 0.02), (0, 0, 0.02), True, 2, False),
                   (half, (0, 0, 0.06), (0.3, 0, 0.02), True, 1, True),
                   (half, (0, 0, 0.12), (0.0, 0.1, 0.06), False, 1, False)], stack_height=0.08)
    episodes = pa.Table.from_pylist([e0[0], e1[0], e2[0], {**e0[0], "episode": 3, "status": "timeout"}])
    objects = pa.Table.from_pylist(e0[1] + e1[1] + e2[1] + [{**r, "episode": 3} for r in e0[1]])
    f = stacking_features(episodes, objects, TOLERANCE_M).to_pylist()
    assert [r["placement"] for r in f] == ["e0/o2", "e1/o2", "e2/o2"]  # the timed-out episode is not judged
    assert [r["success"] for r in f] == [True, False, False]
    assert [r["hull_area_m2"] for r in f] == pytest.approx([0.0, 0.0, 0.5 * 0.3 * 0.1])
    assert [r["contacts_per_object"] for r in f] == pytest.approx([4 / 2 / 3, 2 / 2 / 3, 4 / 2 / 3])
    # Nominal z of the placed box: stack top 0.08 + its final half height 0.02 = 0.10.
    assert [r["height_change_sum_m"] for r in f] == pytest.approx([0.0, -0.08, -0.04 - 0.04])
    assert [r["ground_contacts"] for r in f] == [1, 2, 2]
    assert [r["stack_intact"] for r in f] == [1, 1, 0] and [r["stack_displaced"] for r in f] == [0, 0, 1]
    assert [r["placed_above_top_m"] for r in f] == pytest.approx([0.0, -0.08, -0.04])
    assert [r["placed_distance_xy_m"] for r in f] == pytest.approx([0.05, 0.5, 0.1])
    assert [r["stack_monotonic"] for r in f] == [1, 1, 0]
    assert set(TASKS.get("stacking").mode_features) <= set(STACK_FEATURES_V1.column_names())
    # The success test is in the top member's frame: 0.11 m off along its 0.1 m half length fails.
    e0[1][2]["final_com_x_m"] = 0.11
    moved = stacking_features(pa.Table.from_pylist([e0[0]]), pa.Table.from_pylist(e0[1]), TOLERANCE_M)
    assert moved.column("success").to_pylist() == [False]


def test_bad_box_names_and_assets_are_clear_errors(repo, tmp_path):
    with pytest.raises(ConfigError, match=r"tasks\.stacking\.stack_box_types.*unknown \['005_tomato_soup_can'\]"):
        load_project_params(repo / "params.yaml",
                            ["tasks.stacking.stack_box_types=[003_cracker_box, 005_tomato_soup_can]"])
    with pytest.raises(InputError, match="assets_dir.*does not exist"):
        stacking.stacking_assets(StackingParams(assets_dir=str(tmp_path / "nowhere")))
    for name in ("003_cracker_box", "004_sugar_box"):
        shutil.copytree(repo / "assets" / "ycb" / name, tmp_path / name)
    meta = tmp_path / "004_sugar_box" / "meta.json"
    meta.write_text(json.dumps({**json.loads(meta.read_text()), "mass_kg": 0.0}))
    one = {"stack_box_types": ("003_cracker_box",), "placed_box_types": ("003_cracker_box",)}
    assert "003_cracker_box" in stacking.stacking_assets(StackingParams(assets_dir=str(tmp_path), **one))
    with pytest.raises(InputError, match="004_sugar_box/meta.json: mass_kg: expected a positive mass"):
        stacking.stacking_assets(StackingParams(assets_dir=str(tmp_path)))
    (tmp_path / "003_cracker_box" / "meta.json").write_text("{not json")
    stacking_models.cached_assets.cache_clear()
    load_asset.cache_clear()
    with pytest.raises(InputError, match="003_cracker_box/meta.json: unreadable"):
        stacking.stacking_assets(StackingParams(assets_dir=str(tmp_path), **one))
    shutil.rmtree(tmp_path / "003_cracker_box")
    with pytest.raises(InputError, match="003_cracker_box/meta.json: missing"):
        stacking.stacking_assets(StackingParams(assets_dir=str(tmp_path), **one))


def _stacking_root(root):
    params = write_params(root)
    raw = yaml.safe_load(params.read_text())
    raw["tasks"]["stacking"] = {"episodes": 12}
    params.write_text(yaml.safe_dump(raw, sort_keys=False))
    return root


@pytest.mark.slow
def test_simulate_and_features_stages(tmp_path, outcome):
    root, other = _stacking_root(tmp_path / "a"), _stacking_root(tmp_path / "b")
    assert outcome("run", "simulate", "--task", "stacking", "--root", root, "--workers", "0") == 0
    assert outcome("run", "features", "--task", "stacking", "--root", root) == 0
    # Other shards, same bytes: no episode depends on the ones simulated before it in its process.
    assert outcome("run", "simulate", "--task", "stacking", "--root", other, "--workers", "0",
                   "--set", "simulate.shard_episodes=5") == 0
    paths = TaskPaths(root, "stacking")
    for table in ("episodes_table", "objects_table"):
        first, second = (pq.read_table(getattr(TaskPaths(r, "stacking"), table)) for r in (root, other))
        assert table_digest(first) == table_digest(second)
    episodes, objects = pq.read_table(paths.episodes_table), pq.read_table(paths.objects_table)
    assert episodes.schema.names == STACK_EPISODES_V1.column_names()
    assert objects.schema.names == STACK_OBJECTS_V1.column_names()
    assert episodes.num_rows == 12 and objects.num_rows == sum(episodes.column("n_objects").to_pylist())
    assert set(episodes.column("status").to_pylist()) <= set(STACKING_STATUSES)
    features = pq.read_table(paths.features)
    ok = [e for e, s in zip(episodes.column("episode").to_pylist(), episodes.column("status").to_pylist()) if s == "ok"]
    assert features.column("episode").to_pylist() == ok
    # The render stage's contract: the rebuilt scene has only 'ground' and the bodies o<i>.
    first = episodes.filter(pc.equal(episodes.column("episode"), ok[0])).to_pylist()[0]
    rows = objects.filter(pc.equal(objects.column("episode"), ok[0])).to_pylist()
    model, data = TASKS.get("stacking").final_scene(first, rows, PHYSICS)
    labels = geom_labels(model)
    assert model.ngeom == len(rows) + 1 and len(set(labels[:-1])) == len(rows) + 1
    placed = data.xipos[model.body(f"o{len(rows) - 1}").id]
    assert np.allclose(placed, [rows[-1][f"final_com_{k}_m"] for k in "xyz"], atol=1e-9)


@pytest.mark.parametrize("task", ["stacking", "clutter_placement"])
def test_a_missing_asset_folder_stops_simulate_before_any_shard(tmp_path, outcome, capsys, task):
    write_params(tmp_path)
    status = outcome("run", "simulate", "--task", task, "--root", tmp_path, "--workers", "0",
                     "--set", f"tasks.{task}.assets_dir={tmp_path / 'nowhere'}")
    assert status == 2
    assert f"tasks.{task}.assets_dir" in capsys.readouterr().err
    assert not (tmp_path / "datasets" / task / "episodes").exists()
