"""Benchmark: the modes stage (DBSCAN sweep, keys, catalogue) on the default cuboid dataset.

With ``--root DIR`` it times ``outcome run modes`` on DIR's existing features.parquet;
without, it first builds the default 10,000-episode dataset in a temporary root
(simulate + features, not timed). The last line of output is one JSON object.

    python benchmarks/modes_speed.py --root .      # the repository's own datasets
    python benchmarks/modes_speed.py               # build, then time
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, default=None, help="project root with datasets/TASK/features.parquet")
    parser.add_argument("--task", default="cuboid_placement")
    parser.add_argument("--episodes", type=int, default=10_000, help="episodes to build when --root is not given")
    args = parser.parse_args()

    from cli.main import main as outcome
    from pipeline.paths import TaskPaths

    tmp = None
    root = args.root
    if root is None:
        tmp = tempfile.mkdtemp()
        root = Path(tmp)
        shutil.copy(REPO / "params.yaml", root / "params.yaml")
        overrides = ["--set", f"tasks.{args.task}.episodes={args.episodes}"]
        if outcome(["run", "simulate", "--task", args.task, "--root", str(root), *overrides]) or outcome(
            ["run", "features", "--task", args.task, "--root", str(root)]
        ):
            raise SystemExit("building the dataset failed")
    started = time.perf_counter()
    if outcome(["run", "modes", "--task", args.task, "--root", str(root)]):
        raise SystemExit("modes failed")
    seconds = time.perf_counter() - started
    catalogue = json.loads((TaskPaths(root, args.task).modes_dir / "modes.json").read_text())
    figures = {
        "task": args.task,
        "placements": catalogue["counts"]["placements"],
        "failures": catalogue["counts"]["failures"],
        "modes": [m["key"] for m in catalogue["modes"]],
        "noise_share_of_failures": catalogue["noise_share_of_failures"],
        "sweep_settings": len(catalogue["sweep"]),
        "seconds": round(seconds, 2),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
    }
    if tmp:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"modes on {figures['failures']} failures in {seconds:.1f} s: {', '.join(figures['modes'])}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
