"""Stage ``simulate``: perturbed task executions in MuJoCo, sharded over dask.

Writes ``datasets/<task>/episodes/``: ``shard-NNNNN.mcap`` (trajectories in Foxglove's
schemas), ``episodes.parquet`` (seed, every sampled parameter, status, settle time) and
``objects.parquet`` (sizes, drop pose, final pose, speed and contacts at rest).

Recipes::

    outcome run simulate --task cuboid_placement                       # params.yaml as is
    outcome run simulate --task cuboid_placement --set tasks.cuboid_placement.episodes=200 --workers 2
    DASK_SCHEDULER_ADDRESS=tcp://10.0.0.5:8786 outcome run simulate --task cuboid_placement
"""

from __future__ import annotations

import functools
from collections import Counter
from typing import Any

import pyarrow as pa

from pipeline.artefacts import write_parquet
from pipeline.atomic import staged_dir, write_bytes_atomic
from pipeline.errors import StageError
from pipeline.params import params_hash
from pipeline.provenance import Provenance
from pipeline.restamp import restamp_mcap
from pipeline.runner import make_shards
from pipeline.shard_store import ShardStore, bytes_table, run_with_store, shard_key, table_bytes
from pipeline.stage import StageContext
from stages.placement.params import SimulateParams
from stages.tasks import TASKS
from stages.tasks.episodes import simulate_shard
from stages.tasks.ycb import assets_digest

STAGE = "simulate"


def run(ctx: StageContext) -> dict[str, Any]:
    task = TASKS.get(ctx.task)
    sim: SimulateParams = ctx.params.simulate
    tparams = ctx.task_params
    paths = ctx.paths
    provenance = Provenance(
        schema="", schema_version=0, stage=STAGE, params_hash=params_hash(sim.content_fields(), tparams.scene())
    )
    if task.preflight is not None:
        task.preflight(tparams)
    shards = make_shards(tparams.episodes, sim.shard_episodes)
    work = functools.partial(
        simulate_shard, task_name=ctx.task, task_params_=tparams, seed=sim.seed, physics=sim.physics,
        provenance=provenance,
    )
    # A shard is a function of the task's scene (its episode count aside), simulate's content
    # params, the assets and its episode range (seeded per episode): growing the count keeps it.
    scene = {k: v for k, v in tparams.scene().items() if k != "episodes"}
    keys = {s.index: shard_key(STAGE, simulate_shard.__module__, s, task=ctx.task, scene=scene,
                               simulate=sim.content_fields(), assets=assets_digest(getattr(tparams, "assets_dir", None))) for s in shards}
    store = ShardStore.of(ctx.root, STAGE)

    def unpack(files: dict[str, bytes]) -> tuple[pa.Table, pa.Table, bytes]:
        mcap = restamp_mcap(files["trajectories.mcap"], task.trajectory_profile, provenance)
        return bytes_table(files["episodes.arrow"]), bytes_table(files["objects.arrow"]), mcap

    def pack(result: tuple[pa.Table, pa.Table, bytes]) -> dict[str, bytes]:
        return {"episodes.arrow": table_bytes(result[0]), "objects.arrow": table_bytes(result[1]),
                "trajectories.mcap": result[2]}

    episodes: dict[int, pa.Table] = {}
    objects: dict[int, pa.Table] = {}
    with staged_dir(paths.episodes_dir, episodes=range(tparams.episodes)) as out:
        for shard, (shard_episodes, shard_objects, mcap) in run_with_store(
            work, shards, keys, store, pack, unpack, ctx.runner, f"simulate {ctx.task}", ctx.console
        ):
            write_bytes_atomic(out / paths.shard(shard.index).name, mcap)
            episodes[shard.index], objects[shard.index] = shard_episodes, shard_objects
        episode_table = pa.concat_tables([episodes[i] for i in sorted(episodes)])
        object_table = pa.concat_tables([objects[i] for i in sorted(objects)])
        statuses = Counter(episode_table.column("status").to_pylist())
        not_ok = sum(n for status, n in statuses.items() if status != "ok")
        if not_ok > sim.max_failure_share * len(episode_table):
            raise StageError(
                f"{not_ok} of {len(episode_table)} episodes did not end 'ok' ({dict(statuses)}), above "
                f"simulate.max_failure_share = {sim.max_failure_share}; check tasks.{ctx.task} and simulate.physics"
            )
        write_parquet(out / paths.episodes_table.name, episode_table, task.episode_schema, provenance)
        write_parquet(out / paths.objects_table.name, object_table, task.object_schema, provenance)
    return {
        "episodes": len(episode_table),
        "objects": len(object_table),
        **{f"status {status}": n for status, n in sorted(statuses.items())},
        "shards": len(shards),
        **store.summary(),
        "written to": str(paths.episodes_dir),
    }

