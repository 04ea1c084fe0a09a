"""Shard functions for the cluster fault tests, importable by dask workers (the tests put this folder on PYTHONPATH)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from pipeline.runner import Shard

STARTED_ENV = "OUTCOME_TEST_STARTED_DIR"  # a worker marks here each shard it has started


def sleeping_shard(shard: Shard) -> list[int]:
    """Mark the shard started, then take far longer than any test waits."""
    folder = os.environ.get(STARTED_ENV)
    if folder:
        (Path(folder) / f"shard-{shard.index}").touch()
    time.sleep(60)
    return list(shard.episodes)


def asset_folder_of(shard: Shard) -> tuple[str, bytes]:
    """Where the relative assets setting ``assets/ycb`` resolves on the worker running the shard,
    and the mustard bottle's ``meta.json`` read there."""
    from stages.tasks.ycb import resolve_assets_dir

    folder = resolve_assets_dir("assets/ycb")
    return str(folder), (folder / "006_mustard_bottle" / "meta.json").read_bytes()
