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
from collections import Counter
from pathlib import Path

import pyarrow.parquet as pq
from harness import simulate_and_features, sleep_setting, sleep_tolerance

TASK = "stacking"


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
    parser.add_argument("--sleep-tolerance", type=float, metavar="M_S",
                        help="tasks.*.sleep_tolerance_m_s: MuJoCo island sleeping (default: params.yaml's)")
    args = parser.parse_args()

    with simulate_and_features(TASK, args.episodes, args.workers, seed=args.seed, **sleep_setting(args)) as run:
        mix = _outcome_mix(run.root)
        figures = {**run.figures(), "seed": args.seed, "sleep_tolerance_m_s": sleep_tolerance(TASK, args), **mix}
    print(f"{args.episodes} episodes in {run.wall_s:.1f} s on {args.workers} workers: {figures['episodes_per_s']} episodes/s; "
          f"success {mix['success_share']:.1%}, fell off {mix['fell_off_share']:.1%}, knocked over {mix['knocked_over_share']:.1%}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
