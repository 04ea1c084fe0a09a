"""Benchmark: stage ``actions`` on an existing project root's datasets, trials per second.

Runs ``outcome run actions --task TASK --root ROOT --workers N`` as a subprocess (the
LocalCluster's start counted in the wall time) on a root whose ``datasets/<task>/``
holds ``episodes/``, ``features.parquet`` and ``modes/`` (a finished ``dvc repro``, or
links to one), then reads the trials table it wrote. The last line of output is one
JSON object.

    python benchmarks/actions_speed.py --root /work/actions-run --task cuboid_placement --workers 2
    python benchmarks/actions_speed.py --root /work/actions-run --task clutter_placement --set actions.trials=1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pyarrow.parquet as pq
from harness import REPO, machine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, required=True, help="project root holding the task's datasets")
    parser.add_argument("--task", default="cuboid_placement", help="placement task (default: cuboid_placement)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: one per core)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a params override, repeatable")
    args = parser.parse_args()

    command = [sys.executable, "-m", "cli.main", "run", "actions", "--task", args.task, "--root", str(args.root),
               "--workers", str(args.workers), *(item for kv in args.set for item in ("--set", kv))]
    start = time.perf_counter()
    subprocess.run(command, cwd=REPO, check=True, stdout=subprocess.DEVNULL)
    wall_s = time.perf_counter() - start
    trials = pq.read_table(args.root / "datasets" / args.task / "actions" / "trials.parquet",
                           columns=["primitive", "status"]).to_pylist()
    figures = {
        "benchmark": "actions_speed", "task": args.task, "machine": machine(), "workers": args.workers,
        "trials": len(trials), "wall_s": round(wall_s, 2),
        "trials_per_s": round(len(trials) / wall_s, 1) if wall_s else None,
        "statuses": dict(sorted(Counter(t["status"] for t in trials).items())),
        "per_primitive": dict(sorted(Counter(t["primitive"] for t in trials).items())),
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
