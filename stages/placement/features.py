"""Stage ``features``: outcome features and success of every judged placement.

Reads ``datasets/<task>/episodes/{episodes,objects}.parquet`` and writes
``datasets/<task>/features.parquet`` (schema in :mod:`schemas.features`). Episodes that
did not end ``ok`` (diverged, left the world, timed out) are excluded and counted.

Recipe: ``outcome run features --task cuboid_placement``.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import pyarrow.compute as pc

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.stage import StageContext
from stages.tasks import TASKS

STAGE = "features"


def run(ctx: StageContext) -> dict[str, Any]:
    task = TASKS.get(ctx.task)
    paths = ctx.paths
    episodes = read_parquet(paths.episodes_table, task.episode_schema)
    objects = read_parquet(paths.objects_table, task.object_schema)
    features = task.extract_features(episodes, objects, ctx.params.features.bounds_tolerance_m)
    provenance = Provenance(
        schema="", schema_version=0, stage=STAGE, params_hash=params_hash(ctx.params.features),
        inputs={str(p.relative_to(ctx.root)): file_digest(p) for p in (paths.episodes_table, paths.objects_table)},
    )
    write_parquet(paths.features, features, task.features_schema, provenance)
    statuses = Counter(episodes.column("status").to_pylist())
    successes = int(pc.sum(features.column("success")).as_py() or 0)
    excluded = {f"excluded {s}": n for s, n in sorted(statuses.items()) if s != "ok"}
    return {
        "placements": features.num_rows,
        "successes": successes,
        "success share": round(successes / features.num_rows, 4) if features.num_rows else 0.0,
        **excluded,
        "written to": str(paths.features),
    }

