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
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from harness import REPO, simulate_and_features, sleep_setting, sleep_tolerance

TASK = "clutter_placement"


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
    parser.add_argument("--sleep-tolerance", type=float, metavar="M_S",
                        help="tasks.*.sleep_tolerance_m_s: MuJoCo island sleeping (default: params.yaml's)")
    args = parser.parse_args()

    # The temporary root has no assets: read the repository's (absolute, whatever the cwd).
    with simulate_and_features(TASK, args.episodes, args.workers, seed=args.seed, simulate_set=("simulate.max_failure_share=1.0",),
                               assets_dir=str(REPO / "assets" / "ycb"), **sleep_setting(args)) as run:
        dataset = run.root / "datasets" / TASK
        mix = outcome_mix(dataset / "features.parquet", dataset / "episodes" / "episodes.parquet")
        settle = pq.read_table(dataset / "episodes" / "episodes.parquet", columns=["settle_time_s"]).column(0).to_numpy()
        figures = {**run.figures(), "seed": args.seed, "sleep_tolerance_m_s": sleep_tolerance(TASK, args),
                   "mean_simulated_s": round(float(np.mean(settle)), 3), **mix}
    print(f"{args.episodes} episodes in {run.wall_s:.1f} s on {args.workers} workers: {figures['episodes_per_s']} episodes/s; "
          f"success {mix['success_share']:.1%}, outside {mix['outside_xy_share']:.1%}, above rim {mix['above_rim_share']:.1%}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
