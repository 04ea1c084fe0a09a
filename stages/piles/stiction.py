"""Stage ``stiction``: the extraction effort of every pile object, checked by pull tests (SPEC B).

For every object of every ``ok`` pile of ``datasets/<task>/episodes/`` (task ``piles``):

1. the directed wrench graph from the MuJoCo contacts at rest
   (:func:`stages.tasks.piles.contacts.graph_inputs`, true masses, COMs and friction);
2. the stiction manifold over ``directions`` Fibonacci directions, each sample with the
   mass, friction and contact normals perturbed (``sigma_*``), the GPIS fitted to them and
   its extraction vector with its standard deviation
   (:func:`stages.piles.object_labels.label_problem`);
3. the manifold moved to the top grasp (:func:`stages.piles.object_labels.top_grasp`) and
   intersected with the grasp
   limits: the viable set and the ``extractable`` flag;
4. the ground truth: a pull test along the extraction vector (:mod:`stages.tasks.piles.pull`);
5. the same pull as a robot would measure it: through a simulated wrist force/torque
   sensor read with the appendix A pipeline (:mod:`stages.tasks.piles.wrist`), for every
   object the pull test moved.

Writes ``datasets/<task>/stiction.parquet`` (:data:`schemas.stiction.STICTION_V2`). The
*bound* is ``extraction_force_n + bound_sigmas * std``: the thesis' Newtonian bound with
its uncertainty. Randomness: pile ``e`` draws from
``episode_rng(stiction.seed, "<task>.stiction", e)`` only, objects in index order, so the
table is the same whatever the shards and workers.

Recipe: ``outcome run stiction --task piles [--workers 2]``.
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from typing import Any

import dask
import numpy as np
import pyarrow as pa
from threadpoolctl import threadpool_limits

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.errors import ConfigError, InputError, StageError
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import Shard, episode_rng, make_shards
from pipeline.shard_store import ShardStore, bytes_table, run_with_store, shard_key, table_bytes
from pipeline.stage import StageContext
from schemas.piles import PILE_OBJECTS_V1
from schemas.stiction import CHECKED_PULLS, STICTION_V2
from stages.piles.object_labels import label_problem, top_grasp
from stages.piles.params import StictionParams
from stages.stiction.directions import fibonacci_sphere
from stages.stiction.graph import WrenchGraph
from stages.tasks import TASKS
from stages.tasks.physics import PhysicsParams
from stages.tasks.piles.contacts import graph_inputs
from stages.tasks.piles.pull import PullTest
from stages.tasks.piles.task import final_scene, scene_xml
from stages.tasks.piles.wrist import SKIPPED, WristPull

STAGE = "stiction"


def label_pile(episode: dict, objects: list[dict], physics: PhysicsParams, params: StictionParams,
               rng: np.random.Generator) -> list[dict[str, Any]]:
    """Rows of :data:`STICTION_V2` for one pile at rest (``objects`` in index order)."""
    model, data = final_scene(episode, objects, physics)
    n = len(objects)
    bodies, contacts, _ = graph_inputs(model, data, n, params.side_tolerance, params.near_contact_m)
    graph = WrenchGraph(bodies, contacts, sharing=params.sharing)
    net = graph.net_weights()
    dirs = fibonacci_sphere(params.directions)
    rows = []
    for i, obj in enumerate(objects):  # every label before any pull: trials move the pile
        name, body = f"o{i}", model.body(f"o{i}").id
        grasp = top_grasp(model, data, body, (obj["size_x_m"], obj["size_y_m"], obj["size_z_m"]))
        label = label_problem(graph.problem(name), grasp, params, rng, dirs)
        supports = graph.supports_of(name)
        if any(graph.contacts[k].unseen for k in supports):
            label["status"] = "no_contacts"
        rows.append({"episode": int(episode["episode"]), "object": i, "shape": obj["shape"],
                     "mass_kg": float(obj["mass_kg"]), "mu": float(obj["mu"]), **label,
                     "net_weight_n": float(net[name]), "n_supports": len(supports),
                     "n_loads": len(graph.loads_on(name)),
                     "grasp_x_m": float(grasp[0, 3]), "grasp_y_m": float(grasp[1, 3]), "grasp_z_m": float(grasp[2, 3])})
    pull = PullTest(model, data, params.pull)
    for i, row in enumerate(rows):
        _pull(row, pull, i)
    # The wrist's noise and bias draw after every label, from one seed of the pile's stream.
    wrist_seed = int(rng.integers(2**63))
    wrist = WristPull(scene_xml(episode, objects, physics), pull.qpos0, params.wrist, params.pull.threshold_m)
    for i, row in enumerate(rows):
        _measure(row, wrist, i, np.random.default_rng((wrist_seed, i)))
    return rows


def _measure(row: dict[str, Any], wrist: WristPull, index: int, rng: np.random.Generator) -> None:
    """Repeat a moved pull through the wrist sensor (stages.tasks.piles.wrist); fills the ``measured_*`` columns."""
    result = SKIPPED
    if row["pull_status"] == "moved" and row["true_force_n"] > 0.0:
        direction = np.array([row["extraction_x"], row["extraction_y"], row["extraction_z"]])
        result = wrist.measure(index, direction, row["true_force_n"], rng)
    moved = result.status == "moved"
    row.update({
        "measured_status": result.status, "measured_force_n": result.force_n, "measured_applied_n": result.applied_n,
        "measured_torque_nm": result.torque_nm,
        "measured_error": (result.force_n - row["true_force_n"]) / row["true_force_n"] if moved else 0.0,
        "measured_bound_held": bool(moved and row["bound_n"] >= result.force_n),
    })


def _pull(row: dict[str, Any], pull: PullTest, index: int) -> None:
    """Pull-test the object of ``row`` (body ``o<index>``); fills the truth columns of ``row``."""
    direction = np.array([row["extraction_x"], row["extraction_y"], row["extraction_z"]])
    start = row["bound_n"] if row["bound_n"] > 0.0 else 0.1 * row["mass_kg"] * 9.81
    result = pull.run(index, direction, start)
    checked = result.status in CHECKED_PULLS
    row.update({
        "pull_status": result.status, "true_force_n": result.force_n, "true_held_n": result.held_n,
        "pull_trials": result.trials,
        "bound_held": bool(result.status == "moved" and row["bound_n"] >= result.force_n),
        "bound_ratio": row["bound_n"] / result.force_n if checked and result.force_n > 0.0 else 0.0,
        "nominal_held": bool(result.status == "moved" and row["nominal_force_n"] >= result.force_n),
    })
    if row["status"] == "ok" and result.status != "moved":
        row["status"] = result.status


def label_shard(shard: Shard, piles: list[tuple[dict, list[dict]]], physics: PhysicsParams,
                params: StictionParams, task: str) -> list[dict[str, Any]]:
    """Rows of the piles ``piles[shard.start:shard.stop]`` (runs on a dask worker)."""
    rows: list[dict[str, Any]] = []
    with threadpool_limits(1):  # one core per worker: BLAS threads only thrash the small GP solves
        for episode, objects in piles[shard.start : shard.stop]:
            rng = episode_rng(params.seed, f"{task}.stiction", int(episode["episode"]))
            rows.extend(label_pile(episode, objects, physics, params, rng))
    check_rows(rows, STICTION_V2.column_names())
    return rows


def check_rows(rows: list[dict[str, Any]], columns: list[str]) -> None:
    """Every row has exactly ``columns`` and no NaN or infinity (anything else is a bug).

    Raises:
        StageError: naming the first offending rows and keys.
    """
    wrong = [sorted(set(r) ^ set(columns)) for r in rows if set(r) != set(columns)]
    bad = [(r.get("episode"), k) for r in rows for k, v in r.items()
           if v is None or (isinstance(v, float) and not math.isfinite(v))]
    if wrong or bad:
        raise StageError(f"malformed rows (a bug): columns {wrong[:2]}, non-finite or missing {bad[:5]}")


def ok_piles(episodes: pa.Table, objects: pa.Table) -> list[tuple[dict, list[dict]]]:
    """The ``ok`` piles with their object rows, checked for what a model build cannot take.

    Raises:
        InputError: naming the episode, object and column of a non-positive mass or
            volume or a negative friction coefficient.
    """
    by_episode: dict[int, list[dict]] = {}
    for row in objects.to_pylist():
        for key, ok in (("mass_kg", row["mass_kg"] > 0), ("volume_m3", row["volume_m3"] > 0), ("mu", row["mu"] >= 0)):
            if not (ok and math.isfinite(row[key])):
                raise InputError(f"objects table: episode {row['episode']} object {row['object']}: "
                                 f"{key} = {row[key]!r} (expected {'>= 0' if key == 'mu' else '> 0'})")
        by_episode.setdefault(int(row["episode"]), []).append(row)
    piles = []
    for ep in episodes.to_pylist():
        if ep["status"] == "ok":
            piles.append((ep, sorted(by_episode.get(int(ep["episode"]), []), key=lambda r: r["object"])))
    return piles


def summarise(table: pa.Table) -> dict[str, Any]:
    """Counts, the share of checked objects whose bound held and the median bound/true ratio."""
    rows = table.to_pylist()
    checked = [r for r in rows if r["pull_status"] in CHECKED_PULLS]
    ratios = [r["bound_ratio"] for r in checked if r["bound_ratio"] > 0]
    return {
        "objects": len(rows), "piles": len({r["episode"] for r in rows}), "checked": len(checked),
        "bound_held_share": round(sum(r["bound_held"] for r in checked) / max(len(checked), 1), 4),
        "median_bound_ratio": round(float(np.median(ratios)), 4) if ratios else 0.0,
        "extractable_share": round(sum(r["extractable"] for r in rows) / max(len(rows), 1), 4),
        **_measured_summary(rows),
        **{f"status {s}": n for s, n in sorted(Counter(r["status"] for r in rows).items())},
    }


def _measured_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The wrist measurement against the ideal force: |measured - ideal| / ideal and the bound's share."""
    moved = [r for r in rows if r["measured_status"] == "moved"]
    errors = np.abs([r["measured_error"] for r in moved])
    return {
        "measured": len(moved),
        "measured_error_median": round(float(np.median(errors)), 4) if moved else 0.0,
        "measured_error_p95": round(float(np.percentile(errors, 95)), 4) if moved else 0.0,
        "measured_bound_held_share": round(sum(r["measured_bound_held"] for r in moved) / max(len(moved), 1), 4),
    }


def pile_task(name: str, stage: str, what: str):
    """The task ``name``; a ConfigError unless it is a pile task (``stage`` ``what``s pile tasks)."""
    task = TASKS.get(name)
    if task.object_schema is not PILE_OBJECTS_V1:
        raise ConfigError(f"stage {stage!r} {what} pile tasks (objects schema {PILE_OBJECTS_V1.id}); "
                          f"task {name!r} has {task.object_schema.id}")
    return task


def _pack(rows: list[dict[str, Any]]) -> dict[str, bytes]:
    return {"labels.arrow": table_bytes(pa.Table.from_pylist(rows, schema=STICTION_V2.arrow()))}


def _unpack(files: dict[str, bytes]) -> list[dict[str, Any]]:
    return bytes_table(files["labels.arrow"]).to_pylist()


def run(ctx: StageContext) -> dict[str, Any]:
    task = pile_task(ctx.task, STAGE, "labels")
    params: StictionParams = ctx.params.stiction
    physics = ctx.params.simulate.physics
    paths = ctx.paths
    episodes = read_parquet(paths.episodes_table, task.episode_schema)
    objects = read_parquet(paths.objects_table, task.object_schema)
    piles = ok_piles(episodes, objects)
    work = functools.partial(label_shard, piles=piles, physics=physics, params=params, task=ctx.task)
    results: dict[int, list[dict]] = {}
    shards = make_shards(len(piles), params.shard_piles)
    # Dask's statistical profiler walks every worker's stack 100 times a second, a noticeable
    # share of this CPU-bound stage. Off for the clusters started here (an external one keeps its own).
    # A shard's labels are a function of its piles' rows, the params (the shard size aside), the physics and the code.
    content = params.model_dump(mode="json", exclude={"shard_piles"})
    keys = {s.index: shard_key(STAGE, label_shard.__module__, s, task=ctx.task, piles=piles[s.start:s.stop],
                               stiction=content, physics=physics) for s in shards}
    store = ShardStore.of(ctx.root, STAGE)
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        for shard, rows in run_with_store(work, shards, keys, store, _pack, _unpack, ctx.runner,
                                          f"stiction {ctx.task}", ctx.console):
            results[shard.index] = rows
    table = pa.Table.from_pylist([r for i in sorted(results) for r in results[i]], schema=STICTION_V2.arrow())
    provenance = Provenance(
        schema="", schema_version=0, stage=STAGE,
        params_hash=params_hash(content, physics),
        inputs={str(p.relative_to(ctx.root)): file_digest(p) for p in (paths.episodes_table, paths.objects_table)},
    )
    out = write_parquet(ctx.paths.stiction_table, table, STICTION_V2, provenance)
    return {**summarise(table), **store.summary(), "written to": str(out)}

