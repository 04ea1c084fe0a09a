"""Benchmark: a whole ``make repro``, with the wall time of every stage and the models' scores.

By default it clones this repository's HEAD into a temporary folder (nothing installed,
nothing cached) and runs ``make repro`` there, so the venv install is part of the time.
Every line of the output is stamped with the seconds since the start; a stage's time runs
from its "Running stage" line to the next one (DVC's hashing and lock update included).
The times are summed per kind of stage (simulate, render, train, ...) and per task, and
every ``metrics.json`` under ``models/`` gives its validation and second-test-set score.

    python benchmarks/repro_speed.py                      # fresh clone, make repro, then delete it
    python benchmarks/repro_speed.py --keep /tmp/repro    # the same, keeping the clone and its datasets
    python benchmarks/repro_speed.py --root . --dvc       # dvc repro in this checkout (cached stages skip)
    python benchmarks/repro_speed.py --log repro.log --root /tmp/repro   # a log written before

``--log`` reads a log of lines "SECONDS text" (what this script writes beside the clone as
``repro.log``) instead of running anything. The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from harness import REPO, machine  # noqa: E402

STAGE_LINE = re.compile(r"Running stage '(?P<name>[^'@]+)(?:@(?P<item>[^']+))?'")
END_LINE = "Results:"  # printed by make repro after dvc repro returns


def timestamped_run(command: list[str], cwd: Path, log: Path) -> int:
    """Run ``command`` in ``cwd``; echo and write each output line as "SECONDS line"."""
    started = time.monotonic()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with open(log, "w") as out, subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                                 stderr=subprocess.STDOUT, text=True, bufsize=1) as proc:
        for line in proc.stdout:
            stamped = f"{int(time.monotonic() - started)} {line.rstrip()}"
            print(stamped, flush=True)
            out.write(stamped + "\n")
        returncode = proc.wait()
        out.write(f"{int(time.monotonic() - started)} {END_LINE if returncode == 0 else 'FAILED'}\n")
    return returncode


def stage_times(log_lines: list[str]) -> tuple[list[dict], int]:
    """Each stage run in a timestamped log (name, foreach item, seconds) and the log's last second.

    Lines that do not start with a whole number of seconds are skipped (a log's header).
    """
    starts: list[tuple[str, str | None, int]] = []
    last = 0
    end = None
    for line in log_lines:
        stamp, _, text = line.partition(" ")
        if not stamp.isdigit():
            continue
        last = int(stamp)
        match = STAGE_LINE.match(text)
        if match:
            starts.append((match["name"], match["item"], last))
        elif text.startswith(END_LINE) and end is None:
            end = last
    end = last if end is None else end
    rows = []
    for i, (name, item, t0) in enumerate(starts):
        t1 = starts[i + 1][2] if i + 1 < len(starts) else end
        rows.append({"stage": name, "item": item, "seconds": t1 - t0})
    return rows, end


def kind_of(stage: str) -> str:
    """The group a stage's time is reported in: ``render_robust`` counts as ``render``."""
    for kind in ("simulate", "render", "preprocess", "train", "evaluate"):
        if stage.startswith(kind):
            return kind
    return stage


def item_tasks(params_file: Path) -> dict[str, str]:
    """The task of every variant and ensemble in ``params_file`` (a foreach item of their stages)."""
    train = yaml.safe_load(params_file.read_text())["train"]
    groups = (train.get("variants") or {}, train.get("ensembles") or {})
    return {name: spec["task"] for group in groups for name, spec in group.items()}


def summarise(rows: list[dict], item_task: dict[str, str]) -> tuple[dict, dict, dict]:
    """Seconds per kind of stage, per task, and per kind and task ({kind: {task: s}}).

    A variant's or ensemble's stages count for its task (``item_task``); stages without a
    foreach item (the bandit, the piles) for "no task".
    """
    table: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for row in rows:
        item = row["item"]
        table[kind_of(row["stage"])][item_task.get(item, item) if item else "no task"] += row["seconds"]
    by_kind = {kind: sum(tasks.values()) for kind, tasks in table.items()}
    by_task: dict[str, int] = defaultdict(int)
    for tasks in table.values():
        for task, seconds in tasks.items():
            by_task[task] += seconds
    return by_kind, dict(by_task), {kind: dict(tasks) for kind, tasks in table.items()}


def model_scores(root: Path) -> dict[str, dict]:
    """Validation and second-test-set headline score of every ``metrics.json`` under ``root/models``."""
    scores = {}
    for path in sorted((root / "models").glob("**/metrics.json")):
        metrics = json.loads(path.read_text())
        key = "top1_accuracy" if metrics["kind"] == "classifier" else "presence_accuracy"
        entry = {"model": metrics["model"], "score": key, "validation": round(metrics["validation"][key], 4)}
        if "robust" in metrics:
            entry["second_test_set"] = round(metrics["robust"][key], 4)
        if metrics["kind"] == "segmenter":
            entry["validation_mean_iou"] = round(metrics["validation"]["mean_iou"], 4)
        entry["train_images_per_s"] = metrics.get("train_images_per_s")
        entry["inference_ms_1_core"] = metrics.get("inference_ms_per_image_1_core")
        scores[str(path.parent.relative_to(root / "models"))] = entry
    return scores


def print_table(table: dict[str, dict[str, int]], by_kind: dict[str, int], by_task: dict[str, int]) -> None:
    """Minutes per kind of stage (rows) and task (columns), with the sums."""
    from rich.console import Console
    from rich.table import Table

    tasks = sorted(by_task, key=lambda t: (t == "no task", t))
    view = Table("minutes", *tasks, "all", title="stage time by kind and task")
    for kind in sorted(by_kind, key=lambda k: -by_kind[k]):
        view.add_row(kind, *(f"{table[kind][t] / 60:.1f}" if t in table[kind] else "" for t in tasks),
                     f"{by_kind[kind] / 60:.1f}")
    view.add_row("all", *(f"{by_task[t] / 60:.1f}" for t in tasks), f"{sum(by_kind.values()) / 60:.1f}")
    Console(width=160).print(view)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, help="run (or, with --log, read the models of) this project root")
    parser.add_argument("--keep", type=Path, help="clone into this new folder and keep it")
    parser.add_argument("--dvc", action="store_true", help="run `dvc repro` instead of `make repro` (no install)")
    parser.add_argument("--log", type=Path, help="read this timestamped log instead of running anything")
    args = parser.parse_args()

    clone = None
    if args.log:
        if not args.log.is_file():
            raise SystemExit(f"--log: no such file {args.log}")
        root, returncode = args.root, 0
        log_lines = args.log.read_text().splitlines()
        if any(line.split(" ", 1)[-1] == "FAILED" for line in log_lines[-1:]):
            returncode = 1
    else:
        if args.root and args.keep:
            raise SystemExit("--root and --keep: give one (--keep clones, --root runs in place)")
        if args.root:
            root = args.root.resolve()
        else:
            clone = args.keep.resolve() if args.keep else Path(tempfile.mkdtemp(prefix="repro-")) / "clone"
            if clone.exists():
                raise SystemExit(f"--keep: {clone} exists; give a new folder")
            subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
            root = clone
        command = [str(root / ".venv/bin/dvc"), "repro"] if args.dvc else ["make", "repro"]
        log = root / "repro.log"
        returncode = timestamped_run(command, root, log)
        log_lines = log.read_text().splitlines()

    rows, total = stage_times(log_lines)
    by_kind, by_task, by_kind_and_task = summarise(rows, item_tasks((root or REPO) / "params.yaml"))
    first_stage = min((i for i, line in enumerate(log_lines) if STAGE_LINE.match(line.partition(" ")[2])), default=None)
    install = int(log_lines[first_stage].split(" ", 1)[0]) if first_stage is not None else 0
    complete = any(line.partition(" ")[2].startswith(END_LINE) for line in log_lines)
    figures = {
        "returncode": returncode,
        "complete": complete,
        "total_s": total,
        "before_first_stage_s": install,
        "stages_run": len(rows),
        "by_kind_s": by_kind,
        "by_task_s": by_task,
        "by_kind_and_task_s": by_kind_and_task,
        "stages_s": {f"{r['stage']}@{r['item']}" if r["item"] else r["stage"]: r["seconds"] for r in rows},
        "models": model_scores(root) if root else {},
        "machine": machine(),
    }
    if clone and not args.keep:
        shutil.rmtree(clone.parent, ignore_errors=True)
    print_table(by_kind_and_task, by_kind, by_task)
    state = "FAILED" if returncode else ("ok" if complete else "unfinished log")
    print(f"{state}: {total / 60:.1f} min, {len(rows)} stages "
          f"({install} s before the first); by kind: "
          + ", ".join(f"{k} {v / 60:.1f} min" for k, v in sorted(by_kind.items(), key=lambda kv: -kv[1])))
    print(json.dumps(figures))
    raise SystemExit(returncode)


if __name__ == "__main__":
    main()
