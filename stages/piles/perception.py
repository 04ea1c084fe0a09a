"""Stage ``pile_perception``: the stiction labels from a noisy depth image, as a robot would (SPEC B).

For every ``ok`` pile (task ``piles``), in this order:

1. a camera looks at the pile (distance, elevation, azimuth drawn from
   ``episode_rng(seed, "<task>.perception", e)``); the scene is ray cast
   (:func:`stages.depth.raycast.raycast`) and measured by the Kinect v1 model
   (:func:`stages.depth.kinect.simulate_kinect`); the ground plane is removed by RANSAC
   (:func:`stages.depth.planes.remove_ground_plane`); the rest is back-projected into the
   world frame with the known camera pose (z up, m);
2. singulation (:func:`stages.piles.singulation.singulate`): Open3D DBSCAN splits apart groups that do not touch,
   then region growing across *convex or smooth* neighbour pairs only splits a group at
   its concave creases, where one object meets another (the idea of the thesis'
   Locally Convex Connected Patches, on voxels instead of supervoxels);
3. per candidate (:func:`stages.piles.singulation.estimate_all`): the convex hull of its points and of their drop to
   whatever lies below (another candidate or the ground: a single view sees no
   underside), its volume (m^3), its centroid as the centre of volume (SPEC B: not the
   mean of the points), mass = volume x ``density_kg_m3``;
4. adjacency by proximity (points within ``adjacency_m``): an edge from the candidate
   with the higher centroid to the lower, vertical normal, friction ``assumed_mu``;
   ground contact when its lowest point is within ``ground_contact_m`` of the plane;
5. the labels of :func:`stages.piles.object_labels.label_problem` with this section's
   (larger) sigmas, and their agreement with ``stiction.parquet``: each candidate is
   matched to the object owning most of its points in the clean ray-cast mask.

Writes ``datasets/<task>/perception.parquet`` (:data:`schemas.stiction.PERCEPTION_V1`).
Recipe: ``outcome run pile_perception --task piles``.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import pyarrow as pa
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.errors import InputError
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import Shard, episode_rng, make_shards, run_shards
from pipeline.stage import StageContext
from schemas.stiction import PERCEPTION_V1, STICTION_V2
from stages.piles.object_labels import label_problem
from stages.piles.params import PilePerceptionParams, StictionParams
from stages.piles.singulation import Candidate, estimate_all, singulate, world_points
from stages.piles.stiction import STAGE as STICTION
from stages.piles.stiction import check_rows, ok_piles
from stages.stiction.graph import GROUND, Body, Contact, WrenchGraph
from stages.tasks import TASKS
from stages.tasks.physics import PhysicsParams
from stages.tasks.piles.task import final_scene

STAGE = "pile_perception"


def _graph(cands: list[Candidate], params: PilePerceptionParams) -> WrenchGraph:
    """The wrench graph of the candidates: proximity edges, vertical normals (module docstring)."""
    up = np.array([0.0, 0.0, 1.0])
    bodies = [Body(f"c{k}", c.mass_kg, c.com) for k, c in enumerate(cands)]
    contacts = []
    trees = [cKDTree(c.points) for c in cands]
    for k, c in enumerate(cands):
        if c.lowest_m <= params.ground_contact_m:
            contacts.append(Contact(f"c{k}", GROUND, np.array([c.com[0], c.com[1], 0.0]), up, params.assumed_mu))
        for j in range(k + 1, len(cands)):
            dist, idx = trees[j].query(c.points, distance_upper_bound=params.adjacency_m)
            if not np.isfinite(dist).any():
                continue
            i = int(np.argmin(dist))
            point = 0.5 * (c.points[i] + cands[j].points[idx[i]])
            upper, lower = (k, j) if (c.com[2], -k) > (cands[j].com[2], -j) else (j, k)
            contacts.append(Contact(f"c{upper}", f"c{lower}", point, up, params.assumed_mu))
    return WrenchGraph(bodies, contacts, unseen_mu=params.assumed_mu)


def perceive_pile(episode: dict, objects: list[dict], truth: dict, physics: PhysicsParams,
                  params: PilePerceptionParams, stiction: StictionParams, rng: np.random.Generator) -> list[dict]:
    """Rows of :data:`PERCEPTION_V1` for one pile; ``truth`` maps object -> its stiction row."""
    model, data = final_scene(episode, objects, physics)
    cloud = world_points(model, data, objects, params, rng)
    cands = estimate_all(singulate(cloud, params), cloud, params)
    if not cands:
        return []
    graph = _graph(cands, params)
    net = graph.net_weights()
    sigmas = stiction.model_copy(update={"sigma_mass": params.sigma_mass, "sigma_mu": params.sigma_mu,
                                         "sigma_angle_rad": params.sigma_angle_rad})
    rows = []
    for k, c in enumerate(cands):
        label = label_problem(graph.problem(f"c{k}"), c.grasp_pose(), sigmas, rng)
        match = c.match if c.purity >= 0.5 else -1
        true_row = truth.get(match)
        obj = objects[match] if match >= 0 else None
        true_com = np.array([obj["com_x_m"], obj["com_y_m"], obj["com_z_m"]]) if obj else None
        rows.append({
            "episode": int(episode["episode"]), "candidate": k,
            "status": label["status"] if obj else "no_match", "matched_object": int(match), "purity": float(c.purity),
            "n_points": len(c.points), "volume_m3": c.volume_m3, "mass_kg": c.mass_kg,
            "com_x_m": float(c.com[0]), "com_y_m": float(c.com[1]), "com_z_m": float(c.com[2]),
            **{k2: v for k2, v in label.items() if k2 != "status"},
            "net_weight_n": float(net[f"c{k}"]), "n_supports": len(graph.supports_of(f"c{k}")),
            "n_loads": len(graph.loads_on(f"c{k}")), "neighbours": sum(
                1 for e in graph.contacts if f"c{k}" in (e.upper, e.lower) and GROUND not in (e.upper, e.lower)),
            "true_mass_kg": float(obj["mass_kg"]) if obj else 0.0,
            "com_error_m": float(np.linalg.norm(c.com - true_com)) if obj else 0.0,
            "mean_point_error_m": float(np.linalg.norm(c.points_mean - true_com)) if obj else 0.0,
            "true_extraction_force_n": float(true_row["extraction_force_n"]) if true_row else 0.0,
            "true_extractable": bool(true_row["extractable"]) if true_row else False,
            "extractable_agrees": bool(true_row is not None and true_row["extractable"] == label["extractable"]),
        })
    return rows


def perceive_shard(shard: Shard, piles: list, truth: dict, physics: PhysicsParams,
                   params: PilePerceptionParams, stiction: StictionParams, task: str) -> list[dict]:
    """Rows of ``piles[shard.start:shard.stop]`` (runs on a dask worker)."""
    rows: list[dict] = []
    with threadpool_limits(1):
        for episode, objects in piles[shard.start : shard.stop]:
            e = int(episode["episode"])
            rng = episode_rng(params.seed, f"{task}.perception", e)
            rows.extend(perceive_pile(episode, objects, truth.get(e, {}), physics, params, stiction, rng))
    check_rows(rows, PERCEPTION_V1.column_names())
    return rows


def summarise(table: pa.Table) -> dict[str, Any]:
    """Candidates, matched share, COM errors (hull centroid vs mean of points), agreement."""
    rows = table.to_pylist()
    matched = [r for r in rows if r["matched_object"] >= 0]

    def median(values) -> float:
        return round(float(np.median(values)), 4) if values else 0.0

    return {
        "candidates": len(rows), "matched": len(matched),
        "median_com_error_m": median([r["com_error_m"] for r in matched]),
        "median_mean_point_error_m": median([r["mean_point_error_m"] for r in matched]),
        "median_mass_ratio": median([r["mass_kg"] / r["true_mass_kg"] for r in matched]),
        "median_force_ratio": median([r["extraction_force_n"] / r["true_extraction_force_n"]
                                      for r in matched if r["true_extraction_force_n"] > 0]),
        "extractable_agreement": round(sum(r["extractable_agrees"] for r in matched) / max(len(matched), 1), 4),
    }


def run(ctx: StageContext) -> dict[str, Any]:
    task = TASKS.get(ctx.task)
    params: PilePerceptionParams = ctx.params.pile_perception
    paths = ctx.paths
    episodes = read_parquet(paths.episodes_table, task.episode_schema)
    objects = read_parquet(paths.objects_table, task.object_schema)
    truth_path = ctx.paths.stiction_table
    if not truth_path.exists():
        raise InputError(f"{truth_path}: not found; run 'outcome run {STICTION} --task {ctx.task}' first")
    truth: dict[int, dict[int, dict]] = {}
    for row in read_parquet(truth_path, STICTION_V2).to_pylist():
        truth.setdefault(row["episode"], {})[row["object"]] = row
    piles = ok_piles(episodes, objects)
    work = functools.partial(perceive_shard, piles=piles, truth=truth, physics=ctx.params.simulate.physics,
                             params=params, stiction=ctx.params.stiction, task=ctx.task)
    results: dict[int, list[dict]] = {}
    for shard, rows in run_shards(work, make_shards(len(piles), params.shard_piles), ctx.runner,
                                  f"perception {ctx.task}", ctx.console):
        results[shard.index] = rows
    table = pa.Table.from_pylist([r for i in sorted(results) for r in results[i]], schema=PERCEPTION_V1.arrow())
    inputs = (paths.episodes_table, paths.objects_table, truth_path)
    provenance = Provenance(
        schema="", schema_version=0, stage=STAGE,
        params_hash=params_hash(params.model_dump(mode="json", exclude={"shard_piles"}), ctx.params.stiction,
                                ctx.params.simulate.physics),
        inputs={str(p.relative_to(ctx.root)): file_digest(p) for p in inputs},
    )
    out = write_parquet(ctx.paths.perception_table, table, PERCEPTION_V1, provenance)
    return {**summarise(table), "written to": str(out)}

