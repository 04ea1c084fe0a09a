"""Benchmark: what the sensor randomisation and the robustness suite add to a task's imaging.

Simulates ``--episodes`` episodes of each ``--task`` in a temporary project root (not
timed), then times, in this process (``--workers 0``: CPU seconds are the work itself,
whatever else the machine runs), alternating ``--rounds`` times:

- *before*: ``render`` without randomisation and ``preprocess`` with heights from the
  camera's pose, no registration and no randomised beliefs (the pipeline before the suite);
- *after*: ``render`` and ``preprocess`` at their defaults (randomised sensor, plane
  heights, ECC registration, believed container and intrinsics) plus ``render_shifts`` and
  ``preprocess_shifts`` on the validation share (``train.validation_share``).

The last line of output is one JSON object: CPU seconds per stage (median over rounds) and
the ratio of after to before.

    python benchmarks/robustness_cost.py                             # clutter_placement, 400 episodes
    python benchmarks/robustness_cost.py --task stacking --task cuboid_placement_single --rounds 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

import yaml
from harness import REPO, cpu_s, machine

BEFORE = ("render.randomise.enabled=false", "preprocess.heights=pose", "preprocess.register_before=none",
          "preprocess.randomise.enabled=false")


def _run(outcome, stage: str, task: str, root: Path, overrides: tuple[str, ...]) -> float:
    """CPU seconds of one stage run in this process."""
    sets = [a for o in overrides for a in ("--set", o)]
    started = cpu_s()
    if outcome(["run", stage, "--task", task, "--root", str(root), "--workers", "0", *sets]):
        raise SystemExit(f"{stage} of {task} failed")
    return cpu_s() - started


def measure(outcome, task: str, root: Path, rounds: int) -> dict:
    """Median CPU seconds of each stage before and after, over alternating rounds."""
    before: dict[str, list[float]] = {"render": [], "preprocess": []}
    after: dict[str, list[float]] = {"render": [], "preprocess": [], "render_shifts": [], "preprocess_shifts": []}
    for _ in range(rounds):
        for stage in before:
            before[stage].append(_run(outcome, stage, task, root, BEFORE))
        for stage in after:
            after[stage].append(_run(outcome, stage, task, root, ()))
    median = {side: {s: round(statistics.median(v), 2) for s, v in times.items()}
              for side, times in (("before_cpu_s", before), ("after_cpu_s", after))}
    total_before, total_after = sum(median["before_cpu_s"].values()), sum(median["after_cpu_s"].values())
    return {**median, "ratio_render": round(median["after_cpu_s"]["render"] / median["before_cpu_s"]["render"], 3),
            "ratio_preprocess": round(median["after_cpu_s"]["preprocess"] / median["before_cpu_s"]["preprocess"], 3),
            "ratio_imaging_with_suite": round(total_after / total_before, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", action="append", default=None, help="placement task (repeatable; default "
                                                                       "clutter_placement)")
    parser.add_argument("--episodes", type=int, default=400, help="episodes per task (default 400)")
    parser.add_argument("--rounds", type=int, default=2, help="alternating before/after rounds (default 2)")
    args = parser.parse_args()
    tasks = args.task or ["clutter_placement"]

    from cli.main import main as outcome

    figures: dict = {"episodes": args.episodes, "rounds": args.rounds, "tasks": {}}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        params = yaml.safe_load((REPO / "params.yaml").read_text())
        for task in tasks:
            params["tasks"][task]["episodes"] = args.episodes
            if "assets_dir" in params["tasks"][task]:
                params["tasks"][task]["assets_dir"] = str(REPO / "assets" / "ycb")
        (root / "params.yaml").write_text(yaml.safe_dump(params))
        for task in tasks:
            for stage in ("simulate", "features"):
                _run(outcome, stage, task, root, ())
            figures["tasks"][task] = measure(outcome, task, root, args.rounds)
            print(f"{task}: {json.dumps(figures['tasks'][task])}")
    figures["machine"] = machine()
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
