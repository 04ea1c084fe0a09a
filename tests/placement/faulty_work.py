"""Shard functions that fail on purpose, importable by dask workers (tests put this folder on PYTHONPATH)."""

from __future__ import annotations

from pipeline.runner import Shard


def fail_on_second_shard(shard: Shard) -> list[int]:
    if shard.index == 1:
        raise ValueError("simulated fault")
    return list(shard.episodes)
