"""Every registered task keeps the task contract (stages.tasks.base.Task): episodes that depend
only on their seed, rows that match the task's schemas, finite outcome features, and a
final scene rebuilt from the rows with every object where the simulation left it."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from pipeline.artefacts import table_digest
from pipeline.provenance import Provenance
from pipeline.runner import Shard, episode_rng
from stages.placement.params import SimulateParams
from stages.tasks import TASKS
from stages.tasks.episodes import simulate_shard
from stages.tasks.settings import PIPELINE_BLOCKS, PlacementTaskParams
from tests.conftest import REPO

EPISODES = 3


def _small(name: str):
    task = TASKS.get(name)
    params = task.default_params()
    update = {"episodes": EPISODES}
    if "assets_dir" in type(params).model_fields:
        update["assets_dir"] = str(REPO / "assets" / "ycb")
    return params.model_copy(update=update)


def _shard(name: str, params) -> tuple[pa.Table, pa.Table, bytes]:
    provenance = Provenance("", 0, "simulate", "test")
    return simulate_shard(Shard(0, 0, EPISODES), name, params, 0, SimulateParams().physics, provenance)


@pytest.mark.sim
@pytest.mark.parametrize("name", TASKS.names())
def test_every_task_keeps_the_task_contract(name):
    task = TASKS.get(name)
    params = _small(name)
    # rows that match the schemas (simulate_shard casts them to the task's schemas), the same
    # bytes from the same seeds
    episodes, objects, mcap = _shard(name, params)
    again = _shard(name, params)
    assert (table_digest(episodes), table_digest(objects), mcap) == (
        table_digest(again[0]), table_digest(again[1]), again[2])
    assert episodes.schema.equals(task.episode_schema.arrow()) and objects.schema.equals(task.object_schema.arrow())
    assert episodes.num_rows == EPISODES and sorted(episodes.column("episode").to_pylist()) == list(range(EPISODES))
    ok = pc.equal(episodes.column("status"), "ok")
    assert pc.sum(ok).as_py() >= 1, episodes.column("status").to_pylist()

    # a scene rebuilt from the rows holds every object at its final pose
    rows = {r["episode"]: r for r in episodes.filter(ok).to_pylist()}
    physics = SimulateParams().physics
    for episode, row in rows.items():
        mine = sorted((o for o in objects.to_pylist() if o["episode"] == episode), key=lambda o: o["object"])
        model, data = task.final_scene(row, mine, physics)
        for i, obj in enumerate(mine):
            body = model.body(f"o{i}").id
            assert np.allclose(data.xpos[body], [obj["final_x_m"], obj["final_y_m"], obj["final_z_m"]], atol=1e-9)
            quaternion = [obj["final_qw"], obj["final_qx"], obj["final_qy"], obj["final_qz"]]
            assert abs(abs(float(np.dot(data.xquat[body], quaternion))) - 1.0) < 1e-9

    if task.kind != "placement":
        return
    # a placement task: finite outcome features over its judged placements, by the task's own rule
    assert isinstance(params, PlacementTaskParams) and set(params.scene()).isdisjoint(PIPELINE_BLOCKS)
    features = task.extract_features(episodes, objects, 0.002)
    assert features.schema.equals(task.features_schema.arrow()) and features.num_rows >= 1
    for column in task.mode_features:
        values = features.column(column).to_numpy(zero_copy_only=False).astype(float)
        assert np.isfinite(values).all(), column

    # what the sampler draws first (stage enrich screens candidates with it): one entry per
    # judged placement, and the values the episode's rows recorded
    assert task.drawn_placements is not None
    episode_rows = {r["episode"]: r for r in episodes.to_pylist()}
    for episode in sorted(set(features.column("episode").to_pylist())):
        drawn = task.drawn_placements(params, episode_rng(0, name, episode))
        judged = [o for e, o in zip(features.column("episode").to_pylist(), features.column("object").to_pylist())
                  if e == episode]
        assert sorted(drawn) == sorted(judged)
        for obj, values in drawn.items():
            row = {**episode_rows[episode], **next(o for o in objects.to_pylist() if (o["episode"], o["object"]) == (episode, obj))}
            shared = [k for k in values if k in row]
            assert shared, f"{name}: no drawn value is recorded in its tables"
            for key in shared:
                assert values[key] == pytest.approx(row[key], abs=1e-9), key
            assert all(np.isfinite(v) for v in values.values())
