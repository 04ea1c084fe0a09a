"""Stage ``unpack``: unpack every simulated pile, planner against two baselines (SPEC B).

For every ``ok`` pile of ``datasets/<task>/episodes/`` (task ``piles``) and every strategy
of ``unpack.strategies`` (:mod:`stages.piles.unpack_strategies`: ``planner``, the grasp
candidate selection with proprioceptive probing; ``top_first`` and ``random``, straight up
at the capability limit), the pile is rebuilt at rest and unpacked in MuJoCo
(:mod:`stages.piles.unpack_scene`) until it is cleared or no remaining object can be
extracted.

Writes the folder ``datasets/<task>/unpack/`` (with its MANIFEST.json):

- ``tries.parquet`` (:data:`schemas.unpack.UNPACK_TRIES_V1`): one row per try;
- ``piles.parquet`` (:data:`schemas.unpack.UNPACK_PILES_V1`): one row per pile and strategy;
- ``plots/<strategy>.csv`` (DVC plots): after ``tries`` tries, the mean number of objects
  extracted per pile (a pile that ended keeps its final count).

Randomness: strategy ``s`` on pile ``e`` draws from ``episode_rng(unpack.seed,
"<task>.unpack.<s>", e)`` only, so the tables are the same whatever the shards and workers.

Recipe: ``outcome run unpack --task piles [--workers 2]``.
"""

from __future__ import annotations

import functools
from typing import Any

import dask
import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
from threadpoolctl import threadpool_limits

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.atomic import atomic_path, staged_dir
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import Shard, episode_rng, make_shards, run_shards
from pipeline.stage import StageContext
from schemas.unpack import UNPACK_PILES_V1, UNPACK_TRIES_V1
from stages.piles.params import StictionParams
from stages.piles.stiction import check_rows, ok_piles, pile_task
from stages.piles.unpack_params import UnpackParams
from stages.piles.unpack_scene import PileScene
from stages.piles.unpack_strategies import Unpacking, unpack_planner, unpack_straight_up
from stages.tasks.physics import PhysicsParams
from stages.tasks.piles.task import final_scene

STAGE = "unpack"


def unpack_pile(episode: dict, objects: list[dict], strategy: str, physics: PhysicsParams, stiction: StictionParams,
                unpack: UnpackParams, task: str) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Try rows and the pile row of one pile and strategy (``objects`` in index order)."""
    e = int(episode["episode"])
    rng = episode_rng(unpack.seed, f"{task}.unpack.{strategy}", e)
    if not objects:
        result = Unpacking([], "empty")
    else:
        model, data = final_scene(episode, objects, physics)
        scene = PileScene(model, data, objects, stiction.pull, unpack.settle_s, unpack.rest_speed_m_s)
        if strategy == "planner":
            result = unpack_planner(scene, stiction, unpack, rng)
        else:
            result = unpack_straight_up(scene, strategy, stiction, unpack, rng)
    tries = [{"episode": e, "try_index": k, **row} for k, row in enumerate(result.rows)]
    extracted = sum(r["success"] for r in tries)
    pile = {"episode": e, "strategy": strategy, "status": result.status, "n_objects": len(objects),
            "extracted": extracted, "tries": len(tries), "failed_tries": len(tries) - extracted,
            "work_j": float(sum(r["work_j"] for r in tries)), "immovable": len(objects) - extracted}
    return tries, pile


def unpack_shard(shard: Shard, piles: list[tuple[dict, list[dict]]], physics: PhysicsParams, stiction: StictionParams,
                 unpack: UnpackParams, task: str) -> tuple[list[dict], list[dict]]:
    """Try and pile rows of ``piles[shard.start:shard.stop]``, every strategy (runs on a dask worker)."""
    tries, rows = [], []
    with threadpool_limits(1):  # one core per worker: BLAS threads only thrash the small GP solves
        for episode, objects in piles[shard.start : shard.stop]:
            for strategy in unpack.strategies:
                t, p = unpack_pile(episode, objects, strategy, physics, stiction, unpack, task)
                tries.extend(t)
                rows.append(p)
    check_rows(tries, UNPACK_TRIES_V1.column_names())
    check_rows(rows, UNPACK_PILES_V1.column_names())
    return tries, rows


def progress_curve(tries: pa.Table, piles: pa.Table, strategy: str) -> pa.Table:
    """``tries`` (k = 0 ..) and ``extracted_mean``: mean objects out per pile after k tries."""
    episodes = [p["episode"] for p in piles.to_pylist() if p["strategy"] == strategy]
    per_pile: dict[int, list[bool]] = {e: [] for e in episodes}
    for r in tries.to_pylist():
        if r["strategy"] == strategy:
            per_pile[r["episode"]].append(r["success"])
    longest = max((len(v) for v in per_pile.values()), default=0)
    curve = np.zeros(longest + 1)
    for successes in per_pile.values():
        counts = np.concatenate([[0], np.cumsum(successes)]) if successes else np.zeros(1)
        curve += np.concatenate([counts, np.full(longest + 1 - len(counts), counts[-1])])
    mean = curve / max(len(per_pile), 1)
    return pa.table({"tries": pa.array(np.arange(longest + 1), pa.int64()),
                     "extracted_mean": pa.array(np.round(mean, 4), pa.float64())})


def summarise(tries: pa.Table, piles: pa.Table) -> dict[str, Any]:
    """Per strategy: objects extracted, tries per extracted object, failed tries, work, probing convergence."""
    out: dict[str, Any] = {"piles": len({p["episode"] for p in piles.to_pylist()})}
    rows = tries.to_pylist()
    for strategy in dict.fromkeys(p["strategy"] for p in piles.to_pylist()):
        mine = [p for p in piles.to_pylist() if p["strategy"] == strategy]
        extracted, n_tries = sum(p["extracted"] for p in mine), sum(p["tries"] for p in mine)
        out[strategy] = {
            "objects": sum(p["n_objects"] for p in mine), "extracted": extracted, "tries": n_tries,
            "tries_per_extracted": round(n_tries / max(extracted, 1), 3),
            "failed_tries": sum(p["failed_tries"] for p in mine), "work_j": round(sum(p["work_j"] for p in mine), 2),
            "cleared_piles": sum(p["status"] == "cleared" for p in mine),
            **probing_convergence([r for r in rows if r["strategy"] == strategy]),
        }
    return out


def probing_convergence(rows: list[dict[str, Any]], within: int = 3) -> dict[str, Any]:
    """Objects with a failed try (pile, object, probe series) and the share extracted within ``within`` probes.

    A series runs from an object's first failed try to its success or to the pile's next
    change (or end); it converged when the object was extracted at probe count ``<= within``.
    """
    series: dict[tuple[int, int], bool] = {}
    for r in rows:
        key = (r["episode"], r["object"])
        if not r["success"] and r["probe_count"] == 0:
            series.setdefault(key, False)
        if r["success"] and r["probe_count"] >= 1 and key in series and r["probe_count"] <= within:
            series[key] = True
    converged = sum(series.values())
    return {"objects_with_failed_try": len(series), f"extracted_within_{within}_probes": converged,
            f"share_within_{within}_probes": round(converged / len(series), 4) if series else 0.0}


def _write_csv(path, table: pa.Table) -> None:
    with atomic_path(path) as tmp:
        pacsv.write_csv(table, tmp)


def run(ctx: StageContext) -> dict[str, Any]:
    task = pile_task(ctx.task, STAGE, "unpacks")
    unpack: UnpackParams = ctx.params.unpack
    stiction: StictionParams = ctx.params.stiction
    physics = ctx.params.simulate.physics
    paths = ctx.paths
    episodes = read_parquet(paths.episodes_table, task.episode_schema)
    objects = read_parquet(paths.objects_table, task.object_schema)
    piles = ok_piles(episodes, objects)  # a zero mass or volume: an InputError naming it, before any pile
    work = functools.partial(unpack_shard, piles=piles, physics=physics, stiction=stiction, unpack=unpack, task=ctx.task)
    results: dict[int, tuple[list, list]] = {}
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        for shard, out in run_shards(work, make_shards(len(piles), unpack.shard_piles), ctx.runner,
                                     f"unpack {ctx.task}", ctx.console):
            results[shard.index] = out
    order = sorted(results)
    tries = pa.Table.from_pylist([r for i in order for r in results[i][0]], schema=UNPACK_TRIES_V1.arrow())
    pile_rows = pa.Table.from_pylist([r for i in order for r in results[i][1]], schema=UNPACK_PILES_V1.arrow())
    provenance = Provenance(
        schema="", schema_version=0, stage=STAGE,
        params_hash=params_hash(unpack.model_dump(mode="json", exclude={"shard_piles"}), stiction, physics),
        inputs={str(p.relative_to(ctx.root)): file_digest(p) for p in (paths.episodes_table, paths.objects_table)},
    )
    final = paths.dataset / "unpack"
    with staged_dir(final, episodes=[int(ep["episode"]) for ep, _ in piles]) as out:
        write_parquet(out / "tries.parquet", tries, UNPACK_TRIES_V1, provenance)
        write_parquet(out / "piles.parquet", pile_rows, UNPACK_PILES_V1, provenance)
        for strategy in unpack.strategies:
            _write_csv(out / "plots" / f"{strategy}.csv", progress_curve(tries, pile_rows, strategy))
    return {**summarise(tries, pile_rows), "written to": str(final)}
