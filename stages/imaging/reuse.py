"""The shard store keys of the imaging stages, and their shards in and out of the store.

A frames shard (``render``, ``render_robust``) is a function of its episodes' rows and the
settings that reach :func:`stages.imaging.render.render_shard`; a preprocessed shard
(``preprocess``, ``preprocess_robust``, ``preprocess_shifts``) of its frames file's content
(its data pages, not its provenance: a frames shard reused by a grown dataset carries that
dataset's provenance), the targets and container boxes of its episodes and the
preprocessing. Stored shards are re-stamped with the present run's provenance
(:mod:`pipeline.restamp`), so reuse changes no byte (:mod:`pipeline.shard_store`).
"""

from __future__ import annotations

import json
from collections import Counter
from typing import Any

import pyarrow as pa

from pipeline.provenance import Provenance
from pipeline.restamp import parquet_content_digest, restamp_mcap, restamp_parquet
from pipeline.runner import Shard
from pipeline.shard_store import bytes_table, shard_key, table_bytes
from pipeline.stage import StageContext
from schemas.depth import FRAMES_MCAP_V2, FRAMES_V2, PREPROCESSED_V1
from stages.tasks.ycb import assets_digest


def frame_keys(ctx: StageContext, params: Any, shards: list, work_module: str) -> dict[int, str]:
    """The keys of render shards (each with its ``episode_rows`` and ``object_rows``): the rows,
    the render params, the task's own render settings, the seed, the physics, the assets the
    rows name (``assets_dir``) and the code of ``work_module``."""
    common = {"task": ctx.task, "render": params, "own": ctx.task_params.render,
              "seed": ctx.params.simulate.seed, "physics": ctx.params.simulate.physics}
    folders = {row["assets_dir"] for s in shards for row in s.episode_rows if row.get("assets_dir")}
    assets = {folder: assets_digest(folder) for folder in sorted(folders)}
    return {s.index: shard_key(ctx.stage, work_module, s, rows=s.episode_rows, objects=s.object_rows,
                               assets={f: assets[f] for f in sorted({r.get("assets_dir") for r in s.episode_rows} - {None})},
                               **common)
            for s in shards}


def pack_frames(result: tuple[bytes, bytes, pa.Table]) -> dict[str, bytes]:
    return {"frames.parquet": result[0], "frames.mcap": result[1], "summary.arrow": table_bytes(result[2])}


def unpack_frames(files: dict[str, bytes], provenance: Provenance) -> tuple[bytes, bytes, pa.Table]:
    """A stored render shard stamped with this run's ``provenance``: what ``render_shard`` returns."""
    return (restamp_parquet(files["frames.parquet"], FRAMES_V2, provenance),
            restamp_mcap(files["frames.mcap"], FRAMES_MCAP_V2, provenance), bytes_table(files["summary.arrow"]))


def depth_keys(ctx: StageContext, shards: list[Shard], work_module: str, **settings: Any) -> dict[int, str]:
    """The keys of preprocess shards (each with its frames file's bytes ``data``, the ``classes``
    and ``boxes`` of its episodes): those, ``settings`` (the preprocessing, the class names,
    the params) and the code of ``work_module``."""
    return {s.index: shard_key(ctx.stage, work_module, s, task=ctx.task, frames=parquet_content_digest(s.data),
                               classes=s.classes, boxes=s.boxes, **settings) for s in shards}


def pack_inputs(result: tuple[bytes, dict[str, Any]]) -> dict[str, bytes]:
    data, counts = result
    return {"shard.parquet": data, "counts.json": json.dumps({**counts, "flags": dict(counts["flags"])}).encode()}


def unpack_inputs(files: dict[str, bytes], provenance: Provenance) -> tuple[bytes, dict[str, Any]]:
    """A stored preprocess shard stamped with this run's ``provenance``: what ``preprocess_shard`` returns."""
    counts = json.loads(files["counts.json"])
    counts["flags"] = Counter(counts["flags"])
    return restamp_parquet(files["shard.parquet"], PREPROCESSED_V1, provenance), counts
