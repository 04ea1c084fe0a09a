"""Simulate a block of a task's episodes into its tables and one MCAP trajectory shard.

What stage ``simulate`` runs on every shard, and stage ``enrich`` on the extra episodes it
draws. Episode ``k`` of a stream draws from :func:`pipeline.runner.episode_rng` ``(seed,
stream, k)``; the nominal dataset's stream is the task's name, and an extra episode of
``enrich`` comes from a stream of its own (``<task>.enrich``) and is recorded under the
episode id ``first_id + k``, so the two never share a seed or an id.
"""

from __future__ import annotations

import pyarrow as pa

from pipeline.params import Section
from pipeline.provenance import Provenance
from pipeline.runner import Shard, episode_rng, episode_seed
from stages.tasks.base import TASKS
from stages.tasks.physics import PhysicsParams
from stages.tasks.trajectory_mcap import trajectory_shard


def simulate_shard(
    shard: Shard, task_name: str, task_params_: Section, seed: int, physics: PhysicsParams, provenance: Provenance,
    stream: str | None = None, first_id: int = 0,
) -> tuple[pa.Table, pa.Table, bytes]:
    """Simulate the episodes ``shard.episodes`` of ``stream`` (default: the task's own): their
    episode and object tables, cast to the task's schemas, and their MCAP bytes.

    Runs on a dask worker: everything it needs comes in as arguments (no files read).
    """
    task = TASKS.get(task_name)
    stream = stream or task_name
    results, episode_rows, object_rows = [], [], []
    for k in shard.episodes:
        rng = episode_rng(seed, stream, k)
        result = task.simulate_episode(task_params_, physics, first_id + k, rng)
        state = episode_seed(seed, stream, k).generate_state(1, dtype="uint64")[0]
        result.episode.update(seed=seed, episode_seed=int(state >> 1))
        results.append(result)
        episode_rows.append(result.episode)
        object_rows.extend(result.objects)
    mcap = trajectory_shard(results, task.trajectory_profile, provenance)
    episodes = pa.Table.from_pylist(episode_rows).select(task.episode_schema.column_names())
    objects = pa.Table.from_pylist(object_rows, schema=None) if object_rows else task.object_schema.arrow().empty_table()
    return episodes.cast(task.episode_schema.arrow()), objects.select(task.object_schema.column_names()).cast(
        task.object_schema.arrow()
    ), mcap
