"""A tiny project root for the cluster tests: every placement task, 4 episodes in shards of 2."""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path

import yaml

from cli.main import main
from tests.conftest import REPO, write_params

TASKS = ("cuboid_placement", "cuboid_placement_single", "clutter_placement", "stacking")
STAGES = ("simulate", "render")
EPISODES = 4  # per task, in shards of 2


def tiny_root(root: Path) -> Path:
    """A project root whose every placement task has 4 episodes in shards of 2, the YCB tasks
    reading their assets through the relative setting ``assets/ycb`` (a copy in the root)."""
    params = yaml.safe_load(write_params(root).read_text())
    for task in TASKS:
        params["tasks"][task]["episodes"] = EPISODES
    for task in ("clutter_placement", "stacking"):
        params["tasks"][task]["assets_dir"] = "assets/ycb"
    params["simulate"]["shard_episodes"] = params["render"]["shard_episodes"] = 2
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    shutil.copytree(REPO / "assets" / "ycb", root / "assets" / "ycb")
    return root


def run_stage(root: Path, stage: str, task: str, *args: str) -> int:
    with contextlib.chdir(root):  # relative settings are taken from the submitting side's folder
        return main(["run", stage, "--task", task, "--root", str(root), *args])


def dataset_bytes(root: Path) -> dict[str, bytes]:
    """Every file under ``root/datasets``, by its path there."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted((root / "datasets").rglob("*")) if p.is_file()}
