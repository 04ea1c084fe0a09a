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
