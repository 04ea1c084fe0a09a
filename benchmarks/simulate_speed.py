"""Benchmark: simulate + features of cuboid_placement through the dask runner.

Starts a LocalCluster (one process per worker, counted in the wall time), runs
``outcome run simulate`` and ``outcome run features`` against it in a temporary project
root, then asks every worker for its peak resident memory. The last line of output is
one JSON object.

    python benchmarks/simulate_speed.py                 # 10,000 episodes, one worker per core
    python benchmarks/simulate_speed.py --episodes 2000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=10_000, help="episodes to simulate (default: 10000, the default params)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: one per core)")
    parser.add_argument("--task", default="cuboid_placement")
    args = parser.parse_args()

    from distributed import Client

    from pipeline.cli import main as outcome
    from pipeline.runner import local_cluster

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        params = yaml.safe_load((REPO / "params.yaml").read_text())
        params["tasks"][args.task]["episodes"] = args.episodes
        (root / "params.yaml").write_text(yaml.safe_dump(params))
        started = time.perf_counter()
        with local_cluster(args.workers) as cluster, Client(cluster) as client:
            cluster_s = time.perf_counter() - started
            sim_started = time.perf_counter()
            if outcome(["run", "simulate", "--task", args.task, "--root", str(root), "--scheduler", cluster.scheduler_address]):
                raise SystemExit("simulate failed")
            simulate_s = time.perf_counter() - sim_started
            feat_started = time.perf_counter()
            if outcome(["run", "features", "--task", args.task, "--root", str(root)]):
                raise SystemExit("features failed")
            features_s = time.perf_counter() - feat_started
            wall_s = time.perf_counter() - started
            worker_peaks = client.run(_peak_rss_mb)
    figures = {
        "task": args.task,
        "episodes": args.episodes,
        "workers": args.workers,
        "wall_s": round(wall_s, 2),
        "cluster_start_s": round(cluster_s, 2),
        "simulate_s": round(simulate_s, 2),
        "features_s": round(features_s, 2),
        "episodes_per_s": round(args.episodes / wall_s, 1),
        "worker_peak_rss_mb": round(max(worker_peaks.values()), 1),
        "client_peak_rss_mb": round(_peak_rss_mb(), 1),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
    }
    print(f"{args.episodes} episodes in {wall_s:.1f} s on {args.workers} workers: {figures['episodes_per_s']} episodes/s")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
