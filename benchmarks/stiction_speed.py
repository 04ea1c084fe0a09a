"""Benchmark: the stiction labels of simulated piles, pull tests included, on a dask cluster.

In a temporary project root with the default params.yaml (``--piles`` overrides
``tasks.piles.episodes``): ``outcome run simulate --task piles`` (timed apart), then
``outcome run stiction --task piles`` on a LocalCluster of ``--workers`` processes,
whose start is counted in ``seconds``. The last line of output is one JSON object:
piles (labelled: the ``ok`` ones), objects, seconds, piles_per_minute, bound_held_share
(of the objects whose pull test measured a force), median_bound_ratio (bound / true
force), and more.

    python benchmarks/stiction_speed.py                  # the default 200 piles, one worker per core
    python benchmarks/stiction_speed.py --piles 40 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--piles", type=int, default=None, help="piles to simulate and label (default: params.yaml's)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: one per core)")
    parser.add_argument("--keep", type=Path, default=None, help="copy the stiction table here (optional)")
    args = parser.parse_args()

    import dask
    import pyarrow.parquet as pq
    from distributed import Client

    from cli.main import main as outcome
    from pipeline.paths import TaskPaths
    from pipeline.runner import local_cluster
    from stages.piles.stiction import summarise

    params = yaml.safe_load((REPO / "params.yaml").read_text())
    if args.piles is not None:
        params.setdefault("tasks", {}).setdefault("piles", {})["episodes"] = args.piles
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "params.yaml").write_text(yaml.safe_dump(params))
        started = time.perf_counter()
        if outcome(["run", "simulate", "--task", "piles", "--root", str(root), "--workers", str(args.workers)]):
            raise SystemExit("simulate failed")
        simulate_s = time.perf_counter() - started
        started = time.perf_counter()
        # As the stage does for the clusters it starts: no statistical profiler on the workers.
        with dask.config.set({"distributed.worker.profile.enabled": False}), \
                local_cluster(args.workers) as cluster, Client(cluster):
            cluster_s = time.perf_counter() - started
            if outcome(["run", "stiction", "--task", "piles", "--root", str(root),
                        "--scheduler", cluster.scheduler_address]):
                raise SystemExit("stiction failed")
        seconds = time.perf_counter() - started
        table = pq.read_table(TaskPaths(root, "piles").stiction_table)
        simulated = pq.read_table(root / "datasets" / "piles" / "episodes" / "episodes.parquet").num_rows
        if args.keep is not None:
            args.keep.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(table, args.keep)
    summary = summarise(table)
    figures = {
        "piles": summary["piles"],
        "simulated_piles": simulated,
        "objects": summary["objects"],
        "seconds": round(seconds, 1),
        "piles_per_minute": round(60.0 * summary["piles"] / seconds, 1),
        "bound_held_share": summary["bound_held_share"],
        "median_bound_ratio": summary["median_bound_ratio"],
        "checked_objects": summary["checked"],
        "extractable_share": summary["extractable_share"],
        "statuses": {k.removeprefix("status "): v for k, v in summary.items() if k.startswith("status ")},
        "workers": args.workers,
        "cluster_start_s": round(cluster_s, 1),
        "simulate_s": round(simulate_s, 1),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
    }
    print(f"{summary['piles']} piles ({summary['objects']} objects) labelled in {seconds:.1f} s on {args.workers} "
          f"workers; bound held for {summary['bound_held_share']:.1%}, median bound/true {summary['median_bound_ratio']}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
