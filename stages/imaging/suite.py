"""Stages ``render_shifts`` and ``preprocess_shifts``: the robustness suite's frames and inputs.

The validation episodes of the training split (``train.validation_share``,
``train.split_seed``) measured once per *family* of ``evaluate.shifts``
(:mod:`stages.depth.shifts`), each family one difference between the training frames and a
robot's, at its magnitude, on top of the Kinect model as ``render.kinect`` sets it (never
randomised). Family ``clean`` is the reference: no shift at all.

- ``render_shifts``: every episode's scene is built and ray cast once per frame (after, and
  before the release where the task has one), then measured through each render family
  (``calibration``, ``noise``, ``camera_motion`` and ``occluder`` kinds) with the
  family's draws from ``episode_rng(seed, "<task>.shift.<name>", episode)``. The camera and
  the Kinect noise are the training render's (``<task>.camera``, ``<task>.kinect``), so two
  families differ by their shift alone. Writes
  ``datasets/<task>/suite/depth/<family>/frames-NNNNN.parquet`` (:data:`schemas.depth.FRAMES_V2`).
- ``preprocess_shifts``: the network inputs of every family as ``preprocess`` makes them,
  without its randomised beliefs; the preprocessing families (``container_pose``,
  ``intrinsics`` kinds) preprocess the ``clean`` frames with their belief drawn on the
  family's stream. Writes ``datasets/<task>/suite/preprocessed/<family>/`` (as
  ``preprocessed/``) and ``frames.parquet`` there (:data:`schemas.depth.SUITE_FRAMES_V1`):
  every frame of the family with its render flag; a flagged one (too few valid pixels, the
  container out of view) has no input, and ``evaluate`` counts it as misjudged.

A family that changes only the frame before the release (``camera_motion``, ``occluder``)
is left out for a task without one; ``occluder`` also needs the task's ``release_point``.
"""

from __future__ import annotations

import functools
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.artefacts import write_parquet
from pipeline.atomic import staged_dir, write_bytes_atomic
from pipeline.errors import SchemaError
from pipeline.manifest import folder_manifest
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import run_shards
from pipeline.stage import StageContext
from schemas.depth import FLAG_OK, FRAMES_V2, SUITE_FRAMES_FILE, SUITE_FRAMES_V1
from stages.depth.shifts import CLEAN, PREPROCESS_KINDS, Shift
from stages.imaging.depth_mcap import parquet_bytes, worker_setup
from stages.imaging.measurement import Measurement
from stages.imaging.params import RenderParams
from stages.imaging.preprocess import preparation, preprocess_from
from stages.imaging.render import (
    FrameShard,
    TaskCamera,
    episode_measurement,
    episode_shards,
    episode_tables,
    render_frame,
)
from stages.models.split import validation_mask
from stages.tasks import TASKS
from stages.tasks.base import Task

BEFORE_ONLY = ("camera_motion", "occluder")


def suite_families(shifts: dict[str, Shift], task: Task) -> dict[str, Shift | None]:
    """``clean`` (None) and the switched-on families of ``shifts`` that apply to ``task``, in order."""
    families: dict[str, Shift | None] = {CLEAN: None}
    for name, shift in shifts.items():
        if not shift.enabled:
            continue
        if shift.kind in BEFORE_ONLY and task.scene_before_release is None:
            continue
        if shift.kind == "occluder" and task.release_point is None:
            continue
        families[name] = shift
    return families


def is_rendered(shift: Shift | None) -> bool:
    """Whether a family has frames of its own (else it preprocesses the ``clean`` frames)."""
    return shift is None or shift.kind not in PREPROCESS_KINDS


def validation_episodes(ctx: StageContext) -> set[int]:
    """The episodes of ``ctx.task`` on the validation side of the training split."""
    task = TASKS.get(ctx.task)
    episodes = np.asarray([e for table in episode_tables(ctx.paths, task) for e in table.column("episode").to_pylist()])
    train = ctx.params.train
    val = validation_mask(episodes, train.validation_share, train.split_seed, ctx.params.enrich.validation_share)
    return set(episodes[val].tolist())


def unrandomised(params: RenderParams) -> RenderParams:
    """``params`` with the training render's randomisation off."""
    return params.model_copy(update={"randomise": params.randomise.model_copy(update={"enabled": False})})


def render_families_shard(shard: FrameShard, task_name: str, params: RenderParams, camera: TaskCamera, physics: Any,
                          seed: int, provenance: Provenance, families: tuple[tuple[str, Shift | None], ...]
                          ) -> dict[str, tuple[bytes, Counter]]:
    """One shard's frames through every render family, on a dask worker: family -> (Parquet
    bytes, flag counts). Each episode's scene is cast once per frame and pose."""
    worker_setup()
    rows: dict[str, list[dict]] = {name: [] for name, _ in families}
    for episode, objects in zip(shard.episode_rows, shard.object_rows):
        index = int(episode["episode"])
        casts: dict = {}
        for name, shift in families:
            measurement = (Measurement(params.kinect) if shift is None
                           else episode_measurement(task_name, index, params, seed, (name, shift)))
            row, _ = render_frame(task_name, episode, objects, physics, params, camera, seed, measurement, casts)
            rows[name].append(row)
    return {name: (parquet_bytes(pa.Table.from_pylist(r, schema=FRAMES_V2.arrow()), FRAMES_V2, provenance),
                   Counter(row["flag"] for row in r)) for name, r in rows.items()}


def run_render(ctx: StageContext) -> dict[str, Any]:
    """Render the validation episodes of ``ctx.task`` through every render family of the suite."""
    task = TASKS.get(ctx.task)
    families = tuple((n, s) for n, s in suite_families(ctx.params.evaluate.shifts, task).items() if is_rendered(s))
    params = unrandomised(ctx.params.render)
    shards, provenance, n_episodes = episode_shards(ctx, params, validation_episodes(ctx), stage="render_shifts")
    work = functools.partial(render_families_shard, task_name=ctx.task, params=params,
                             camera=TaskCamera.of(params, ctx.task_params.render, ctx.task),
                             physics=ctx.params.simulate.physics, seed=ctx.params.simulate.seed, provenance=provenance,
                             families=families)
    flags = {name: Counter() for name, _ in families}
    with staged_dir(ctx.paths.suite_depth_dir) as out:
        for name, _ in families:
            (out / name).mkdir()
        for shard, results in run_shards(work, shards, ctx.runner, f"render_shifts {ctx.task}", ctx.console):
            for name, (data, counts) in results.items():
                write_bytes_atomic(out / name / f"frames-{shard.index:05d}.parquet", data)
                flags[name].update(counts)
    return {
        "validation episodes": n_episodes,
        **{f"{name} frames (flagged)": f"{sum(c.values())} ({sum(c.values()) - c.get(FLAG_OK, 0)})"
           for name, c in flags.items()},
        "written to": str(ctx.paths.suite_depth_dir),
    }


def frame_flags(depth_dir: Path) -> pa.Table:
    """Every frame of a family's ``depth_dir`` with its flag (:data:`SUITE_FRAMES_V1`), by episode."""
    files = folder_manifest(depth_dir).files("frames-*.parquet")
    tables = [pq.read_table(f, columns=["episode", "flag"], page_checksum_verification=True) for f in files]
    return pa.concat_tables(tables).sort_by("episode") if tables else SUITE_FRAMES_V1.arrow().empty_table()


def run_preprocess(ctx: StageContext) -> dict[str, Any]:
    """The network inputs of every family of the suite."""
    task = TASKS.get(ctx.task)
    depth_root = ctx.paths.suite_depth_dir
    if not depth_root.is_dir():
        raise SchemaError(f"{depth_root}: the suite's frames not found; run 'outcome run render_shifts --task "
                          f"{ctx.task}' first")
    summary: dict[str, Any] = {}
    with staged_dir(ctx.paths.suite_preprocessed_dir) as out:
        for name, shift in suite_families(ctx.params.evaluate.shifts, task).items():
            source = depth_root / (name if is_rendered(shift) else CLEAN)
            if not source.is_dir():
                raise SchemaError(f"{source}: family {name!r} has no frames; run 'outcome run render_shifts --task "
                                  f"{ctx.task}' again (evaluate.shifts changed)")
            beliefs = None if is_rendered(shift) else shift
            prep = preparation(ctx, beliefs=beliefs, stream=f"{ctx.task}.shift.{name}")
            done = preprocess_from(ctx, source, out / name, prep, stage="preprocess_shifts",
                                   hash_extra={"family": name, "shift": None if shift is None else shift.model_dump(mode="json")})
            flags = frame_flags(source)
            provenance = Provenance(schema="", schema_version=0, stage="preprocess_shifts",
                                    params_hash=params_hash({"family": name}),
                                    inputs={str(f.relative_to(ctx.root)): file_digest(f)
                                            for f in folder_manifest(source).files("frames-*.parquet")})
            write_parquet(out / name / SUITE_FRAMES_FILE, flags, SUITE_FRAMES_V1, provenance)
            flagged = sum(1 for flag in flags.column("flag").to_pylist() if flag != FLAG_OK)
            summary[f"{name} images (flagged frames)"] = f"{done['images']} ({flagged})"
    summary["written to"] = str(ctx.paths.suite_preprocessed_dir)
    return summary
