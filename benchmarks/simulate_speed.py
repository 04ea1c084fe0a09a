"""Benchmark: simulate + features of cuboid_placement through the dask runner.

Starts a LocalCluster (one process per worker, counted in the wall time), runs
``outcome run simulate`` and ``outcome run features`` against it in a temporary project
root, then asks every worker for its CPU time and peak resident memory. The last line of
output is one JSON object.

    python benchmarks/simulate_speed.py                 # 10,000 episodes, one worker per core
    python benchmarks/simulate_speed.py --episodes 2000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os

from harness import simulate_and_features


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=10_000, help="episodes to simulate (default: 10000, the default params)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: one per core)")
    parser.add_argument("--task", default="cuboid_placement")
    args = parser.parse_args()

    with simulate_and_features(args.task, args.episodes, args.workers) as run:
        figures = run.figures()
    print(f"{args.episodes} episodes in {run.wall_s:.1f} s on {args.workers} workers: {figures['episodes_per_s']} episodes/s")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
