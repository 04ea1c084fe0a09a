"""Benchmark: simulate + features of the task ``stacking`` through the dask runner, and its outcome mix.

Starts a LocalCluster (one single-threaded process per worker, its start counted in the
wall time), runs ``outcome run simulate`` and ``outcome run features`` against it in a
temporary project root, asks every worker for its peak resident memory and counts the
outcomes: success, fell off (placed box not on the top, stack intact) and knocked over
(a stack member displaced), plus the episode statuses. The last line of output is one
JSON object. The requirement is 60 episodes/s or more on two cores; on a shared machine
the wall-clock figure drops with the load, so the workers' CPU seconds are reported too.

    python benchmarks/stacking_speed.py                       # 1000 episodes, 2 workers
    python benchmarks/stacking_speed.py --episodes 5000 --workers 2 --seed 1
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from collections import Counter
from pathlib import Path

import pyarrow.parquet as pq
import yaml

REPO = Path(__file__).resolve().parents[1]
TASK = "stacking"


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _outcome_mix(root: Path) -> dict:
    """Shares of the judged episodes, and the status counts, from the written tables."""
    from pipeline.paths import TaskPaths

    paths = TaskPaths(root, TASK)
    features = pq.read_table(paths.features).to_pydict()
    n = len(features["success"])
    success = sum(features["success"])
    knocked = sum(1 for s, intact in zip(features["success"], features["stack_intact"]) if not s and not intact)
    statuses = Counter(pq.read_table(paths.episodes_table).column("status").to_pylist())
    return {
        "judged": n,
        "success_share": round(success / n, 4),
        "fell_off_share": round((n - success - knocked) / n, 4),
        "knocked_over_share": round(knocked / n, 4),
        "statuses": dict(sorted(statuses.items())),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000, help="episodes to simulate (default: 1000)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default: 2)")
    parser.add_argument("--seed", type=int, default=0, help="simulate.seed")
    args = parser.parse_args()

    from distributed import Client

    from pipeline.cli import main as outcome
    from pipeline.runner import local_cluster

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        params = yaml.safe_load((REPO / "params.yaml").read_text())
        params["tasks"].setdefault(TASK, {})["episodes"] = args.episodes
        params["simulate"]["seed"] = args.seed
        (root / "params.yaml").write_text(yaml.safe_dump(params))
        started = time.perf_counter()
        with local_cluster(args.workers) as cluster, Client(cluster) as client:
            cluster_s = time.perf_counter() - started
            cpu_before = sum(client.run(_cpu_s).values())
            sim_started = time.perf_counter()
            if outcome(["run", "simulate", "--task", TASK, "--root", str(root), "--scheduler", cluster.scheduler_address]):
                raise SystemExit("simulate failed")
            simulate_s = time.perf_counter() - sim_started
            worker_cpu_s = sum(client.run(_cpu_s).values()) - cpu_before
            feat_started = time.perf_counter()
            if outcome(["run", "features", "--task", TASK, "--root", str(root)]):
                raise SystemExit("features failed")
            features_s = time.perf_counter() - feat_started
            wall_s = time.perf_counter() - started
            worker_peaks = client.run(_peak_rss_mb)
        mix = _outcome_mix(root)
    figures = {
        "task": TASK,
        "episodes": args.episodes,
        "workers": args.workers,
        "seed": args.seed,
        "wall_s": round(wall_s, 2),
        "cluster_start_s": round(cluster_s, 2),
        "simulate_s": round(simulate_s, 2),
        "features_s": round(features_s, 2),
        "episodes_per_s": round(args.episodes / wall_s, 1),
        "simulate_episodes_per_s": round(args.episodes / simulate_s, 1),
        # CPU the workers spent simulating: unlike the wall time, other work on the machine barely changes it
        "worker_cpu_s": round(worker_cpu_s, 2),
        "episodes_per_worker_cpu_s": round(args.episodes / worker_cpu_s, 1),
        **mix,
        "worker_peak_rss_mb": round(max(worker_peaks.values()), 1),
        "client_peak_rss_mb": round(_peak_rss_mb(), 1),
        "load_average_1min": round(os.getloadavg()[0], 2),  # other work on the machine slows the figure
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
    }
    print(f"{args.episodes} episodes in {wall_s:.1f} s on {args.workers} workers: {figures['episodes_per_s']} episodes/s; "
          f"success {mix['success_share']:.1%}, fell off {mix['fell_off_share']:.1%}, knocked over {mix['knocked_over_share']:.1%}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
