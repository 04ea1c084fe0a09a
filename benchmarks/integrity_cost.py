"""Benchmark: what manifests, locks and checksums add to the ``render`` and ``preprocess`` stages.

Checks out ``--base`` (a revision without them) beside this tree, builds one project root
per side with its own code (``simulate`` and ``features``; not timed; preprocess labels by success), then times
``render`` and ``preprocess`` of ``--task`` on each side, alternating sides ``--rounds``
times. Every run is a fresh ``outcome`` process in one worker (``--workers 0``), timed by its
CPU seconds (user + system, import included: the stage as ``dvc repro`` runs it) and its
wall seconds.

The side-by-side ratios carry the host's noise (a few per cent on these two cores), so the
benchmark also times, in this process, what the integrity work itself costs on this tree's
outputs: writing each folder's manifest (every file hashed) and a reader's full check of it
(sha256 of every file), as a share of the stage's median CPU time.

The last line of output is one JSON object: the median CPU and wall seconds per stage and
side, the ratios of this tree to the base, the direct costs and the bytes each stage wrote.

    python benchmarks/integrity_cost.py --base be1e928
    python benchmarks/integrity_cost.py --base be1e928 --task stacking --episodes 200 --rounds 5
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from harness import REPO, machine

from pipeline.manifest import build_manifest, folder_manifest

STAGES = ("render", "preprocess")
SETUP = ("simulate", "features")


def _child_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(tree: Path, stage: str, task: str, root: Path) -> tuple[float, float]:
    """(CPU s, wall s) of ``outcome run STAGE`` with the code of ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OUTCOME_WORKERS": "0"}
    code = "import sys; from cli.main import main; sys.exit(main(sys.argv[1:]))"
    cpu, wall = _child_cpu_s(), time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, "run", stage, "--task", task, "--root", str(root)], check=False,
                          cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"{stage} of {task} with {tree} failed:\n{done.stderr[-3000:]}")
    return _child_cpu_s() - cpu, time.perf_counter() - wall


def _size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", required=True, help="git revision to compare with (one without manifests)")
    parser.add_argument("--task", default="clutter_placement", help="placement task (default clutter_placement)")
    parser.add_argument("--episodes", type=int, default=150, help="episodes (default 150)")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base_tree = tmp / "base"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "-q", "--detach", str(base_tree), args.base],
                       check=True)
        try:
            trees = {"base": base_tree, "this": REPO}
            roots = {}
            for side, tree in trees.items():
                root = tmp / f"root-{side}"
                root.mkdir()
                params = yaml.safe_load((tree / "params.yaml").read_text())
                params["tasks"][args.task]["episodes"] = args.episodes
                if "assets_dir" in params["tasks"][args.task]:
                    params["tasks"][args.task]["assets_dir"] = str(tree / "assets" / "ycb")
                params["labels"]["orphans"] = "warn"
                (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
                for stage in SETUP:
                    _run(tree, stage, args.task, root)
                roots[side] = root
            times = {side: {stage: {"cpu": [], "wall": []} for stage in STAGES} for side in trees}
            for round_ in range(args.rounds):
                order = list(trees) if round_ % 2 == 0 else list(trees)[::-1]
                for stage in STAGES:
                    for side in order:
                        cpu, wall = _run(trees[side], stage, args.task, roots[side])
                        times[side][stage]["cpu"].append(cpu)
                        times[side][stage]["wall"].append(wall)
            medians = {side: {stage: {k: round(statistics.median(v), 2) for k, v in t.items()}
                              for stage, t in stages.items()} for side, stages in times.items()}
            ratios = {f"{stage}_{kind}": round(medians["this"][stage][kind] / medians["base"][stage][kind], 3)
                      for stage in STAGES for kind in ("cpu", "wall")}
            both = {kind: round(sum(medians["this"][s][kind] for s in STAGES) /
                                sum(medians["base"][s][kind] for s in STAGES), 3) for kind in ("cpu", "wall")}
            paths = {"render": "depth", "preprocess": "preprocessed"}
            written = {stage: _size(roots["this"] / "datasets" / args.task / folder) for stage, folder in paths.items()}
            direct = {}
            build_manifest(roots["this"] / "datasets" / args.task / "preprocessed")  # imports, not timed
            for stage, folder in paths.items():
                out = roots["this"] / "datasets" / args.task / folder
                started = time.process_time()
                build_manifest(out)
                folder_manifest(out, hashed=True)
                spent = time.process_time() - started
                direct[stage] = {"manifest_and_check_cpu_s": round(spent, 3),
                                 "share_of_stage": round(spent / medians["this"][stage]["cpu"], 4)}
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base_tree)], check=False)
    print(json.dumps({"benchmark": "integrity_cost", "machine": machine(), "base": args.base, "task": args.task,
                      "episodes": args.episodes, "rounds": args.rounds, "median_s": medians, "ratio": ratios,
                      "ratio_render_and_preprocess": both, "direct": direct, "bytes_written": written}))


if __name__ == "__main__":
    main()
