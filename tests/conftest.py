"""Shared fixtures: the repository root, tiny parameter files and a CLI runner."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from pipeline.cli import main

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo() -> Path:
    return REPO


def write_params(root: Path, **task_overrides) -> Path:
    """Copy the default params.yaml into ``root`` with a tiny cuboid_placement block."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["tasks"]["cuboid_placement"].update({"episodes": 24, **task_overrides})
    params["simulate"]["shard_episodes"] = 8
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
