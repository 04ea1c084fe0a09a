"""Stage ``actions``: the corrective-action primitives tried on the failures of every mode.

For every mode of ``modes.json`` (``success`` and ``noise`` excluded) it draws up to
``actions.episodes_per_mode`` failed placements, and runs every primitive that
``actions.candidates.<task>`` lists on each, ``actions.trials`` times with independent
perturbations, through the dask runner. Each trial rebuilds the placement's episode at
rest, acts, settles and is judged by the task's own success rule
(:mod:`stages.actions.trial`); its new outcome mode is ``success`` or the mode whose
standardised centroid is nearest.

Writes ``datasets/<task>/actions/``: ``trials.parquet`` (:data:`schemas.actions.ACTION_TRIALS_V1`)
and ``summary.json`` (per mode and primitive P(success) with its 95 % Wilson interval,
the mean cost, the best and the recommended primitive; :mod:`stages.modes.action_summary`);
and the DVC plot ``datasets/<task>/actions.csv`` (the same rates and intervals).

Randomness: a placement's draw key and every trial's generator come from
``simulate.seed`` through streams of their own, keyed by (task, episode, object) and
(task, episode, object, primitive, trial), never by shard or worker: the same trials
whatever the worker count, and a placement drawn stays drawn as the dataset grows
unless new placements rank before it.

Recipe: ``outcome run actions --task cuboid_placement``; then ``outcome modes cuboid_placement``.
"""

from __future__ import annotations

import csv
import functools
import json
from collections import defaultdict
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.atomic import atomic_path, staged_dir
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import Shard, make_shards, run_shards, task_key
from pipeline.stage import StageContext
from schemas.actions import ACTION_TRIALS_V1
from schemas.modes import MODES_V1, NOISE, SUCCESS
from stages.actions import PRIMITIVES, ActionParams
from stages.actions.checks import check_candidates, primitive_params
from stages.actions.trial import run_trial
from stages.modes.action_summary import INTERVAL_DOC, primitive_summary, recommend, write_summary
from stages.modes.catalogue import read_catalogue
from stages.modes.params import ActionsParams
from stages.tasks import TASKS

STAGE = "actions"
DRAW_STREAM = task_key("actions/draw")  # the stream of the placements' draw keys
TRIAL_STREAM = task_key("actions/trial")  # the stream of the trials' generators


def draw_key(seed: int, task: str, episode: int, obj: int) -> int:
    """A placement's rank among its mode's failures (smallest drawn first): a function of
    (seed, task, episode, object) only, so growing the dataset keeps every existing key."""
    sequence = np.random.SeedSequence([seed, task_key(task), DRAW_STREAM, episode, obj])
    return int(sequence.generate_state(1, dtype=np.uint64)[0])


def trial_rng(seed: int, task: str, episode: int, obj: int, primitive: str, trial: int) -> np.random.Generator:
    """The generator of one trial (PCG64), from (seed, task, episode, object, primitive, trial) only."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(
        [seed, task_key(task), TRIAL_STREAM, episode, obj, task_key(primitive), trial])))


def draw(modes: list[dict], keys: list[str], per_mode: int, seed: int, task: str) -> dict[str, list[dict]]:
    """Up to ``per_mode`` placements (``modes.parquet`` rows) of each mode key, by draw key."""
    drawn: dict[str, list[dict]] = {}
    for key in keys:
        members = [row for row in modes if row["mode"] == key]
        members.sort(key=lambda r: (draw_key(seed, task, r["episode"], r["object"]), r["episode"], r["object"]))
        drawn[key] = sorted(members[:per_mode], key=lambda r: (r["episode"], r["object"]))
    return drawn


def nearest_mode(features: dict[str, Any], columns: list[str], mean: np.ndarray, scale: np.ndarray,
                 keys: list[str], centroids_z: np.ndarray) -> str:
    """``success`` when the task's rule says so, else the key of the nearest standardised centroid."""
    if features["success"]:
        return SUCCESS
    if not keys:
        return NOISE
    z = (np.array([float(features[c]) for c in columns]) - mean) / scale
    return keys[int(np.argmin(np.linalg.norm(centroids_z - z, axis=1)))]


def actions_shard(shard: Shard, items: list[tuple], scenes: dict[int, tuple[dict, list[dict]]], task_name: str,
                  task_params: Any, physics: Any, primitives: dict[str, ActionParams], bounds_tolerance_m: float,
                  seed: int, centroids: dict[str, Any]) -> list[dict]:
    """The trial rows of ``items[shard.start:shard.stop]``; runs on a dask worker, reads no file.

    Each item is ``(placement, episode, object, mode, primitive, trial)``; ``scenes`` maps
    an episode to its row and object rows; ``primitives`` every primitive's resolved params.
    """
    task = TASKS.get(task_name)
    columns, keys = centroids["features"], centroids["keys"]
    mean, scale, centres = (np.asarray(centroids[k], dtype=float) for k in ("mean", "scale", "centroids_z"))
    rows = []
    for placement, episode, obj, mode, name, trial in items[shard.start : shard.stop]:
        primitive = PRIMITIVES.get(name)
        chosen = primitives[name]
        episode_row, object_rows = scenes[episode]
        judged = [o["object"] for o in object_rows].index(obj)
        result = run_trial(task, task_params, physics, episode_row, object_rows, judged, primitive, chosen,
                           trial_rng(seed, task_name, episode, obj, name, trial), bounds_tolerance_m)
        new_mode = None if result.features is None else nearest_mode(result.features, columns, mean, scale, keys, centres)
        rows.append({"placement": placement, "episode": episode, "object": obj, "mode": mode, "primitive": name,
                     "trial": trial, "status": result.status, "success": result.success, "new_mode": new_mode,
                     "cost_s": chosen.cost_s, "sampled": json.dumps(result.sampled, sort_keys=True)})
    return rows


def _centroids(catalogue: dict[str, Any]) -> dict[str, Any]:
    columns = catalogue["features"]
    mean, scale = np.array(catalogue["scaler"]["mean"]), np.array(catalogue["scaler"]["scale"])
    keys = [m["key"] for m in catalogue["modes"]]
    centres = np.array([[m["centroid"][c] for c in columns] for m in catalogue["modes"]]).reshape(len(keys), len(columns))
    return {"features": columns, "keys": keys, "mean": mean.tolist(), "scale": scale.tolist(),
            "centroids_z": ((centres - mean) / scale).tolist()}


def _write_plot(path, modes: list[dict]) -> None:
    """The DVC plot: one row per mode and primitive judged at least once."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["mode_primitive", "p_success", "ci95_low", "ci95_high", "mean_cost_s", "judged"])
        for mode in modes:
            for f in mode["primitives"]:
                if f["judged"]:
                    writer.writerow([f"{mode['key']} / {f['primitive']}", f["p_success"], *f["ci95"],
                                     f["mean_cost_s"], f["judged"]])


def run(ctx: StageContext) -> dict[str, Any]:
    task = TASKS.get(ctx.task)
    params: ActionsParams = ctx.params.actions
    seed = ctx.params.simulate.seed
    paths = ctx.paths
    candidates = tuple(params.candidates.get(ctx.task, ()))
    primitives = primitive_params(params.primitives)
    check_candidates(task, candidates, f"actions.candidates.{ctx.task}")
    catalogue = read_catalogue(paths.modes_dir / "modes.json")
    modes_table = read_parquet(paths.modes_dir / "modes.parquet", MODES_V1)
    episodes = read_parquet(paths.episodes_table, task.episode_schema)
    objects = read_parquet(paths.objects_table, task.object_schema)
    keys = [m["key"] for m in catalogue["modes"]]
    drawn = draw(modes_table.to_pylist(), keys, params.episodes_per_mode, seed, ctx.task)
    items = [(r["placement"], r["episode"], r["object"], key, name, trial)
             for key in keys for r in drawn[key] for name in candidates for trial in range(params.trials)]
    needed = {r["episode"] for rows in drawn.values() for r in rows}
    episode_rows = {r["episode"]: r for r in episodes.to_pylist() if r["episode"] in needed}
    object_rows: dict[int, list[dict]] = defaultdict(list)
    for row in objects.to_pylist():
        if row["episode"] in needed:
            object_rows[row["episode"]].append(row)
    scenes = {e: (episode_rows[e], sorted(object_rows[e], key=lambda o: o["object"])) for e in sorted(needed)}
    inputs = {str(p.relative_to(ctx.root)): file_digest(p) for p in (
        paths.episodes_table, paths.objects_table, paths.modes_dir / "modes.parquet", paths.modes_dir / "modes.json")}
    provenance = Provenance("", 0, STAGE, params_hash(
        {**params.content_fields(), "primitives": {name: p.model_dump(mode="json") for name, p in primitives.items()}},
        ctx.params.simulate.physics, {"seed": seed, "bounds_tolerance_m": ctx.params.features.bounds_tolerance_m}),
        inputs)
    work = functools.partial(
        actions_shard, items=items, scenes=scenes, task_name=ctx.task, task_params=ctx.task_params,
        physics=ctx.params.simulate.physics, primitives=primitives, bounds_tolerance_m=ctx.params.features.bounds_tolerance_m,
        seed=seed, centroids=_centroids(catalogue))
    shards = make_shards(len(items), params.shard_trials)
    results: dict[int, list[dict]] = {}
    if items:
        for shard, rows in run_shards(work, shards, ctx.runner, f"actions {ctx.task}", ctx.console):
            results[shard.index] = rows
    trial_rows = [row for i in sorted(results) for row in results[i]]
    table = pa.Table.from_pylist(trial_rows, schema=ACTION_TRIALS_V1.arrow()) if trial_rows else \
        ACTION_TRIALS_V1.arrow().empty_table()
    by_mode: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for row in trial_rows:
        by_mode[row["mode"]][row["primitive"]].append(row)
    sizes = {m["key"]: m["size"] for m in catalogue["modes"]}
    summary_modes = []
    for key in keys:
        figures = [primitive_summary(name, by_mode[key][name]) for name in candidates]
        best, chosen = recommend(figures, params.recommend_tolerance)
        summary_modes.append({"key": key, "size": sizes[key], "placements": len(drawn[key]),
                              "primitives": figures, "best": best, "recommended": chosen})
    summary = {"task": ctx.task, "provenance": provenance.__dict__, "candidates": list(candidates),
               "trials_per_placement": params.trials, "interval": INTERVAL_DOC,
               "recommend_tolerance": params.recommend_tolerance, "modes": summary_modes}
    if not candidates:
        summary["note"] = f"actions.candidates lists no primitive for {ctx.task}: nothing was tried"
    with staged_dir(paths.actions_dir) as out:
        write_parquet(out / "trials.parquet", table, ACTION_TRIALS_V1, provenance)
        write_summary(out / "summary.json", summary)
    _write_plot(paths.actions_plot, summary_modes)
    printed: dict[str, Any] = {"trials": len(trial_rows), "placements": sum(len(v) for v in drawn.values())}
    for mode in summary_modes:
        for f in mode["primitives"]:
            if f["judged"]:
                printed[f"{mode['key']} {f['primitive']}"] = (
                    f"{f['p_success']:.1%} [{f['ci95'][0]:.1%}, {f['ci95'][1]:.1%}] of {f['judged']}"
                    + (f", excluded {f['excluded']}" if f["excluded"] else ""))
        printed[f"{mode['key']} recommended"] = mode["recommended"] or "-"
    if not candidates:
        printed["note"] = summary["note"]
    printed["written to"] = str(paths.actions_dir)
    return printed
