"""Benchmark: simulate + features of clutter_placement through the dask runner, and its outcome mix.

Starts a LocalCluster (one process per worker, counted in the wall time), runs
``outcome run simulate`` and ``outcome run features`` against it in a temporary project
root, asks every worker for its CPU time and peak resident memory, and counts the outcomes of the
manipuland (SPEC A2): success, centroid outside the bin in XY, centroid inside in XY but
above the rim. The last line of output is one JSON object.

    python benchmarks/clutter_speed.py                      # 1000 episodes, one worker per core
    python benchmarks/clutter_speed.py --episodes 5000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import resource
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import yaml

REPO = Path(__file__).resolve().parents[1]
TASK = "clutter_placement"


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB


def _cpu_s() -> float:
    """CPU time this process has used (user + system, s)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def outcome_mix(features_path: Path, episodes_path: Path) -> dict:
    """Shares of success / outside in XY / above the rim among the ok episodes, and every status's share."""
    features = pq.read_table(features_path)
    statuses = Counter(pq.read_table(episodes_path, columns=["status"]).column("status").to_pylist())
    total = sum(statuses.values())
    success = features.column("success").to_numpy(zero_copy_only=False)
    outside = features.column("rel_xy_max").to_numpy() > 1.0
    failed_inside = ~success & ~outside
    return {
        "judged": features.num_rows,
        "success_share": round(float(success.mean()), 4),
        "outside_xy_share": round(float(outside.mean()), 4),
        "above_rim_share": round(float(failed_inside.mean()), 4),
        "status_shares": {s: round(n / total, 4) for s, n in sorted(statuses.items())},
        "support_counts": dict(Counter(features.column("support").to_pylist())),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000, help="episodes to simulate (default: 1000)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: one per core)")
    parser.add_argument("--seed", type=int, default=0, help="simulate.seed")
    args = parser.parse_args()

    from distributed import Client, LocalCluster

    from pipeline.cli import main as outcome

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        params = yaml.safe_load((REPO / "params.yaml").read_text())
        block = params["tasks"].setdefault(TASK, {})
        # The temporary root has no assets: read the repository's (absolute, whatever the cwd).
        block.update(episodes=args.episodes, assets_dir=str(REPO / "assets" / "ycb"))
        params["simulate"]["seed"] = args.seed
        (root / "params.yaml").write_text(yaml.safe_dump(params))
        started = time.perf_counter()
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
            cluster_s = time.perf_counter() - started
            cpu_before = client.run(_cpu_s)
            sim_started = time.perf_counter()
            if outcome(["run", "simulate", "--task", TASK, "--root", str(root), "--scheduler", cluster.scheduler_address,
                        "--set", "simulate.max_failure_share=1.0"]):
                raise SystemExit("simulate failed")
            simulate_s = time.perf_counter() - sim_started
            cpu_after = client.run(_cpu_s)
            feat_started = time.perf_counter()
            if outcome(["run", "features", "--task", TASK, "--root", str(root)]):
                raise SystemExit("features failed")
            features_s = time.perf_counter() - feat_started
            wall_s = time.perf_counter() - started
            worker_peaks = client.run(_peak_rss_mb)
        dataset = root / "datasets" / TASK
        mix = outcome_mix(dataset / "features.parquet", dataset / "episodes" / "episodes.parquet")
        settle = pq.read_table(dataset / "episodes" / "episodes.parquet", columns=["settle_time_s"]).column(0).to_numpy()
    figures = {
        "task": TASK,
        "episodes": args.episodes,
        "workers": args.workers,
        "wall_s": round(wall_s, 2),
        "cluster_start_s": round(cluster_s, 2),
        "simulate_s": round(simulate_s, 2),
        "features_s": round(features_s, 2),
        "episodes_per_s": round(args.episodes / wall_s, 1),
        "simulate_episodes_per_s": round(args.episodes / simulate_s, 1),
        # Independent of other work on the machine: episodes per CPU-second of the workers.
        "episodes_per_worker_cpu_s": round(args.episodes / sum(cpu_after[w] - cpu_before[w] for w in cpu_after), 1),
        "mean_simulated_s": round(float(np.mean(settle)), 3),
        **mix,
        "worker_peak_rss_mb": round(max(worker_peaks.values()), 1),
        "client_peak_rss_mb": round(_peak_rss_mb(), 1),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
    }
    print(f"{args.episodes} episodes in {wall_s:.1f} s on {args.workers} workers: {figures['episodes_per_s']} episodes/s; "
          f"success {mix['success_share']:.1%}, outside {mix['outside_xy_share']:.1%}, above rim {mix['above_rim_share']:.1%}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
