"""Benchmark: grow a dataset from N to 2N episodes with the shard store, against a fresh 2N build.

In a temporary folder, one project root builds ``simulate``, ``features``, ``render`` and
``preprocess`` of a task at N episodes, then grows to 2N (``tasks.<task>.episodes`` raised,
the same stages run again, reusing the stored shards); a second root builds the same stages
at 2N from nothing, each of its stages run right after the grown one's (so both sides meet
the same load on the machine). Each stage is ``outcome run`` in a process of its own with its own
LocalCluster, as ``dvc repro`` runs it. Every file of the two datasets (manifests included)
is compared byte for byte. The last line of output is one JSON object: the wall times, the
ratio grow / fresh, the shards each stage reused and computed, and whether the bytes agree.

    python benchmarks/grow_dataset.py                           # 1,000 -> 2,000 cuboid episodes
    python benchmarks/grow_dataset.py --episodes 10000 --workers 2
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from harness import machine, write_params

STAGES = ("simulate", "features", "render", "preprocess")
OUTCOME = Path(sys.executable).parent / "outcome"


def run_stage(root: Path, task: str, workers: int, stage: str) -> dict[str, float]:
    """Run ``stage`` in ``root``: its wall time (s) and its store counts."""
    started = time.perf_counter()
    result = subprocess.run([str(OUTCOME), "run", stage, "--task", task, "--root", str(root),
                             "--workers", str(workers)], check=False, capture_output=True, text=True,
                            env={**os.environ, "COLUMNS": "200"})
    if result.returncode != 0:
        raise SystemExit(f"outcome run {stage} failed in {root}:\n{result.stdout}{result.stderr}")
    figures = {"s": round(time.perf_counter() - started, 2)}
    for line in (result.stdout + result.stderr).splitlines():
        cells = [c.strip() for c in line.split("│") if c.strip()]
        if len(cells) == 2 and cells[0] in ("shards reused", "shards computed"):
            figures[cells[0].split()[1]] = int(cells[1])
    return figures


def files(root: Path, task: str) -> dict[str, str]:
    folder = root / "datasets" / task
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000, help="N: the first build's episodes; it grows to 2N")
    parser.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: one per core)")
    parser.add_argument("--task", default="cuboid_placement")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="grow-") as folder:
        grown, fresh = Path(folder) / "grown", Path(folder) / "fresh"
        for root, episodes in ((grown, args.episodes), (fresh, 2 * args.episodes)):
            root.mkdir()
            write_params(root, args.task, episodes)
        first = {stage: run_stage(grown, args.task, args.workers, stage) for stage in STAGES}
        write_params(grown, args.task, 2 * args.episodes)
        grow, built = {}, {}
        for stage in STAGES:  # side by side, stage after stage: both sides see the same load on the machine
            grow[stage] = run_stage(grown, args.task, args.workers, stage)
            built[stage] = run_stage(fresh, args.task, args.workers, stage)
        ours, theirs = files(grown, args.task), files(fresh, args.task)
    total = {name: round(sum(s["s"] for s in run.values()), 1) for name, run in
             (("first_s", first), ("grow_s", grow), ("fresh_s", built))}
    figures = {
        "task": args.task, "episodes": args.episodes, "grown_to": 2 * args.episodes, "workers": args.workers,
        **total, "grow_over_fresh": round(total["grow_s"] / total["fresh_s"], 3),
        "identical": ours == theirs, "files": len(theirs),
        "differing": sorted(k for k in ours.keys() | theirs.keys() if ours.get(k) != theirs.get(k))[:10],
        "grow_stages": grow, "fresh_stages": built, "machine": machine(),
    }
    print(f"{args.task}: {args.episodes} -> {2 * args.episodes} episodes grown in {total['grow_s']} s, "
          f"fresh in {total['fresh_s']} s ({figures['grow_over_fresh']:.0%}); bytes identical: {figures['identical']}")
    print(json.dumps(figures))
    if not figures["identical"]:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
