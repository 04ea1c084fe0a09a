"""Shared fixtures: the repository root, tiny parameter files and a CLI runner."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

import stages  # noqa: F401 - first: its MuJoCo headless default precedes any test's import of mujoco
from cli.main import main
from pipeline.paths import TaskPaths

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo() -> Path:
    return REPO


def write_params(root: Path, **task_overrides) -> Path:
    """Copy the default params.yaml into ``root`` with a tiny cuboid_placement block."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["tasks"]["cuboid_placement"].update({"episodes": 24, **task_overrides})
    params["tasks"]["cuboid_placement_single"]["episodes"] = 24
    for name in ("clutter_placement", "stacking"):  # the YCB tasks, from the repository's assets
        params["tasks"][name].update({"episodes": 24, "assets_dir": str(REPO / "assets" / "ycb")})
    params["simulate"]["shard_episodes"] = 8
    # Small and quick everywhere else too: the stages have tests of their own.
    # Two epochs for every model, variants included, and eager: compiling each input shape
    # costs more than training these few images (train.compile has tests of its own).
    params["train"].update({"epochs": 2, "compile": False, "threads": 1, "validation_share": 0.25})
    for block in params["tasks"].values():
        if "train" in block:
            block["train"]["epochs"] = None  # every task's models: train.epochs
    for variant in params["train"]["variants"].values():
        variant.pop("epochs", None)
    params["evaluate"]["timing_runs"] = 5
    params["actions"].update({"episodes_per_mode": 4, "trials": 1})  # its own tests try more
    # A few extra episodes per task, so every pipeline run passes through enrich's rounds.
    params["enrich"].update({"min_images_per_mode": 4, "min_validation_per_mode": 1, "max_episodes": 6,
                             "round_episodes": 3, "candidates_per_round": 200})
    if "piles" in params["tasks"]:
        params["tasks"]["piles"]["episodes"] = 2
    params["bandit"]["runs"] = 20  # the bandit stage has its own tests; keep pipeline runs quick
    root.mkdir(parents=True, exist_ok=True)
    path = root / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


@pytest.fixture
def tiny_root(tmp_path: Path) -> Path:
    """A project root with a small params.yaml (24 episodes in shards of 8)."""
    write_params(tmp_path)
    return tmp_path


@pytest.fixture
def outcome():
    """Run the ``outcome`` CLI in-process; returns its exit status."""

    def run(*args: str) -> int:
        return main([str(a) for a in args])

    return run


TASK = "cuboid_placement"
# Drops closer to the container than the thesis's 2W make both failure modes common
# enough to cluster in a small test dataset.
SMALL = {"episodes": 800, "drop_offset_widths": 0.75}
SWEEP = ("--set", "modes.min_samples=[10, 20, 40]")


def make_dataset(outcome, root: Path, seed: int) -> TaskPaths:
    write_params(root, **SMALL)
    assert outcome("run", "simulate", "--task", TASK, "--root", root, "--workers", "0", "--set", f"simulate.seed={seed}") == 0
    assert outcome("run", "features", "--task", TASK, "--root", root) == 0
    return TaskPaths(root, TASK)


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """A small cuboid dataset (800 episodes) with its modes, shared by the tests (read-only)."""
    from cli.main import main

    root = tmp_path_factory.mktemp("modes")
    paths = make_dataset(lambda *a: main([str(x) for x in a]), root, seed=0)
    assert main(["run", "modes", "--task", TASK, "--root", str(root), *SWEEP]) == 0
    shutil.copy(Path(__file__).resolve().parents[1] / "labels" / f"{TASK}.yaml", root / "labels.yaml")
    return paths
