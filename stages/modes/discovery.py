"""Stage ``modes``: discover failure modes with DBSCAN and give them stable keys (SPEC A4).

Reads ``datasets/<task>/features.parquet``; success is its own mode (key ``success``);
the failures are standardised and clustered by a scored DBSCAN sweep
(:mod:`stages.modes.clustering`); DBSCAN's noise points are outliers (``noise``), not a mode.
Writes ``datasets/<task>/modes/``: ``modes.parquet`` (placement -> mode key),
``modes.json`` (the catalogue: every mode's key, size, centroid in original units,
what sets it apart, exemplar placements; the chosen eps and min_samples, the score and
the whole sweep), and the DVC plots ``k_distance.csv`` and ``sweep.csv``.

Recipe: ``outcome run modes --task cuboid_placement``; then ``outcome modes cuboid_placement``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from rich.progress import Progress
from sklearn.preprocessing import StandardScaler

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.atomic import atomic_path
from pipeline.errors import SchemaError, StageError
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.stage import StageContext
from schemas.modes import MODES_V1, NOISE, SUCCESS
from stages.modes.catalogue import read_catalogue, write_catalogue
from stages.modes.clustering import best, sweep
from stages.modes.keys import assign_keys, slug
from stages.modes.params import ModesParams
from stages.tasks import TASKS

STAGE = "modes"
SCORE_DOC = "silhouette of the non-noise failures (standardised) - noise_penalty * noise share"


def _previous(path: Path, features: list[str], scaler: StandardScaler) -> tuple[list[str], np.ndarray, str]:
    """Keys and standardised centroids of the previous catalogue, if usable."""
    if not path.exists():
        return [], np.zeros((0, len(features))), "no previous catalogue"
    try:
        old = read_catalogue(path)
    except SchemaError as error:
        return [], np.zeros((0, len(features))), f"previous catalogue ignored: {error}"
    if old.get("features") != features:
        return [], np.zeros((0, len(features))), "previous catalogue ignored: another feature set"
    keys = [m["key"] for m in old["modes"]]
    centroids = np.array([[m["centroid"][f] for f in features] for m in old["modes"]]).reshape(len(keys), len(features))
    return keys, scaler.transform(centroids) if len(keys) else centroids, "matched to the previous catalogue"


def _difference(z: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Standardised mean of the members minus that of the other failures (all, if none)."""
    rest = z[~inside].mean(axis=0) if (~inside).any() else 0.0
    return z[inside].mean(axis=0) - rest


def _write_plots(modes_dir: Path, curves: dict[int, np.ndarray], records: list[dict]) -> None:
    with atomic_path(modes_dir / "k_distance.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["min_samples", "rank_share", "distance"])
        for k, curve in curves.items():
            for i in np.unique(np.linspace(0, len(curve) - 1, 400).astype(int)):
                writer.writerow([k, round(i / max(len(curve) - 1, 1), 5), round(float(curve[i]), 6)])
    with atomic_path(modes_dir / "sweep.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(records[0]) + ["setting"])
        writer.writeheader()
        for record in records:
            writer.writerow({**record, "setting": f"k={record['min_samples']} q={record['eps_quantile']}"})


def run(ctx: StageContext) -> dict[str, Any]:
    task = TASKS.get(ctx.task)
    params: ModesParams = ctx.params.modes
    paths = ctx.paths
    table = read_parquet(paths.features, task.features_schema)
    features = list(task.mode_features)
    success = table.column("success").to_numpy(zero_copy_only=False)
    x = np.stack([table.column(f).to_numpy().astype(float) for f in features], axis=1)
    failures = np.flatnonzero(~success)
    mode_of = np.where(success, SUCCESS, NOISE).astype(object)
    provenance = Provenance("", 0, STAGE, params_hash(params), {str(paths.features.relative_to(ctx.root)): file_digest(paths.features)})
    scaler = StandardScaler().fit(x[failures] if len(failures) else x)
    catalogue: dict[str, Any] = {"task": ctx.task, "provenance": provenance.__dict__, "features": features,
                                 "score": SCORE_DOC, "scaler": {"mean": scaler.mean_.tolist(), "scale": scaler.scale_.tolist()}}
    modes: list[dict] = []
    changes: dict = {}
    records: list[dict] = []
    curves: dict[int, np.ndarray] = {}
    if len(failures) == 0:
        catalogue["note"] = "no failures: every placement succeeded, so there is nothing to cluster"
    else:
        z = scaler.transform(x[failures])
        with Progress(console=ctx.console, transient=True) as progress:
            bar = progress.add_task(f"DBSCAN sweep on {len(failures)} failures", total=len(params.min_samples) * len(params.eps_quantiles))
            results, curves = sweep(z, params.min_samples, params.eps_quantiles, params.max_noise_share,
                                    params.noise_penalty, params.silhouette_sample, params.seed, lambda: progress.advance(bar))
        records = [r.record() for r in results]
        chosen = best(results)
        if chosen is None:
            lowest = min(r.noise_share for r in results)
            raise StageError(
                f"{paths.features}: no clustering of the {len(failures)} failures leaves at most "
                f"modes.max_noise_share = {params.max_noise_share:.0%} as noise (the least noisy left {lowest:.0%}); "
                "widen modes.eps_quantiles or lower modes.min_samples"
            )
        catalogue["chosen"] = chosen.record()
        labels = chosen.labels
        prev_keys, prev_z, how = _previous(paths.modes_dir / "modes.json", features, scaler)
        clusters = sorted(np.unique(labels[labels >= 0]), key=lambda c: (-(labels == c).sum(), c))
        centroids_z = np.array([z[labels == c].mean(axis=0) for c in clusters])
        # What sets each mode apart: its mean minus the other failures' mean, in sd.
        diffs = [_difference(z, labels == c) for c in clusters]
        slugs = [slug(dict(zip(features, d)), task.feature_words, params.key_min_difference) for d in diffs]
        keys, key_changes = assign_keys(centroids_z, slugs, prev_keys, prev_z, params.match_max_distance, {SUCCESS, NOISE})
        changes = {"how": how, **key_changes.as_dict()}
        for c, key, centroid_z, diff in zip(clusters, keys, centroids_z, diffs):
            inside = labels == c
            members = failures[inside]
            mode_of[members] = key
            order = np.argsort(np.linalg.norm(z[inside] - centroid_z, axis=1), kind="stable")[: params.exemplars]
            modes.append({
                "key": key, "size": int(inside.sum()),
                "share_of_failures": round(float(inside.mean()), 6),
                "share_of_placements": round(float(inside.sum() / len(success)), 6),
                "centroid": {f: float(v) for f, v in zip(features, x[members].mean(axis=0))},
                "sets_apart": [{"feature": features[i], "difference_sd": round(float(diff[i]), 3)}
                               for i in np.argsort(-np.abs(diff))[:3]],
                "exemplars": [table.column("placement")[int(members[i])].as_py() for i in order],
            })
    noise = int((mode_of == NOISE).sum())
    catalogue.update({
        "counts": {"placements": len(success), "success": int(success.sum()), "failures": len(failures), "noise": noise},
        "noise_share_of_failures": round(noise / len(failures), 6) if len(failures) else 0.0,
        "modes": modes, "key_changes": changes, "sweep": records,
    })
    modes_table = pa.table({"placement": table.column("placement"), "episode": table.column("episode"),
                            "object": table.column("object"), "mode": pa.array(mode_of.tolist(), pa.string())})
    paths.modes_dir.mkdir(parents=True, exist_ok=True)
    write_parquet(paths.modes_dir / "modes.parquet", modes_table, MODES_V1, provenance)
    if records:
        _write_plots(paths.modes_dir, curves, records)
    write_catalogue(paths.modes_dir / "modes.json", catalogue)
    summary: dict[str, Any] = {"placements": len(success), "successes": int(success.sum()), "failures": len(failures)}
    summary.update({f"mode {m['key']}": f"{m['size']} ({m['share_of_failures']:.1%} of failures)" for m in modes})
    if len(failures):
        summary["noise"] = f"{noise} ({noise / len(failures):.1%} of failures)"
        c = catalogue["chosen"]
        summary["chosen"] = f"eps {c['eps']:.3f}, min_samples {c['min_samples']}, score {c['score']:.3f}"
        for kind in ("new", "vanished"):
            if changes.get(kind):
                summary[f"keys {kind}"] = ", ".join(changes[kind])
        for old, heirs in changes.get("split", {}).items():
            summary[f"split {old}"] = " + ".join(heirs)
    else:
        summary["note"] = catalogue["note"]
    summary["written to"] = str(paths.modes_dir)
    return summary

