"""Benchmark: the ``unpack`` stage (planner and baselines) on simulated piles, wall time included.

Either on an existing project root (``--root``: its params.yaml and its
``datasets/piles/episodes``, e.g. a copy of a reproduction with the piles linked in), or
in a temporary root with the default params.yaml (``--piles`` overrides
``tasks.piles.episodes``; ``outcome run simulate --task piles`` is timed apart). The
stage runs with ``--workers`` processes (their start counted in ``seconds``). The last
line of output is one JSON object: piles, seconds, piles_per_minute and, per strategy,
objects extracted, tries per extracted object, failed tries, work (J) and the probing
convergence (objects extracted within 3 probes after a failed try).

    python benchmarks/unpack_speed.py --root /work/piles-unpack --workers 2
    python benchmarks/unpack_speed.py --piles 20 --workers 2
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


def _run_unpack(root: Path, workers: int) -> float:
    from cli.main import main as outcome

    started = time.perf_counter()
    if outcome(["run", "unpack", "--task", "piles", "--root", str(root), "--workers", str(workers)]):
        raise SystemExit("unpack failed")
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=None, help="project root with the piles simulated (optional)")
    parser.add_argument("--piles", type=int, default=None, help="piles to simulate without --root (default: params.yaml's)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: one per core)")
    args = parser.parse_args()

    import pyarrow.parquet as pq

    from cli.main import main as outcome
    from stages.piles.unpack import summarise

    simulate_s = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        root = args.root
        if root is None:
            root = Path(tmp)
            params = yaml.safe_load((REPO / "params.yaml").read_text())
            if args.piles is not None:
                params.setdefault("tasks", {}).setdefault("piles", {})["episodes"] = args.piles
            (root / "params.yaml").write_text(yaml.safe_dump(params))
            started = time.perf_counter()
            if outcome(["run", "simulate", "--task", "piles", "--root", str(root), "--workers", str(args.workers)]):
                raise SystemExit("simulate failed")
            simulate_s = time.perf_counter() - started
        seconds = _run_unpack(root, args.workers)
        out = root / "datasets" / "piles" / "unpack"
        summary = summarise(pq.read_table(out / "tries.parquet"), pq.read_table(out / "piles.parquet"))
    piles = summary.pop("piles")
    figures = {
        "piles": piles,
        "seconds": round(seconds, 1),
        "piles_per_minute": round(60.0 * piles / seconds, 1),
        "strategies": summary,
        "workers": args.workers,
        "simulate_s": round(simulate_s, 1),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
    }
    print(f"{figures['piles']} piles unpacked by {len(summary)} strategies in {seconds:.1f} s on {args.workers} workers")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
