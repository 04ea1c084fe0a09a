"""The piles stages end to end through the CLI: simulate, stiction (1 and 2 workers), perception, plots."""

from __future__ import annotations

import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from pipeline.artefacts import read_parquet, table_digest
from pipeline.paths import TaskPaths
from schemas.stiction import PERCEPTION_V1, STICTION_V2
from tests.conftest import REPO

pytestmark = [pytest.mark.sim, pytest.mark.slow]
TASK = "piles"


def _root(path: Path) -> Path:
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params.setdefault("tasks", {})[TASK] = {**params.get("tasks", {}).get(TASK, {}), "episodes": 4, "n_objects": [3, 5]}
    params.setdefault("stiction", {})["shard_piles"] = 2
    path.mkdir(parents=True, exist_ok=True)
    (path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def _finite(table) -> bool:
    return all(math.isfinite(v) for name in table.column_names if table.schema.field(name).type == "double"
               for v in table.column(name).to_pylist())


def test_stiction_tables_agree_across_workers_and_feed_perception_and_plots(tmp_path, outcome) -> None:
    one, two = _root(tmp_path / "one"), _root(tmp_path / "two")
    for root in (one, two):
        assert outcome("run", "simulate", "--task", TASK, "--root", root, "--workers", "0") == 0
    assert outcome("run", "stiction", "--task", TASK, "--root", one, "--workers", "0") == 0
    assert outcome("run", "stiction", "--task", TASK, "--root", two, "--workers", "2") == 0  # a real LocalCluster
    tables = [read_parquet(TaskPaths(root, TASK).stiction_table, STICTION_V2) for root in (one, two)]
    assert table_digest(tables[0]) == table_digest(tables[1])
    table = tables[0]
    episodes = pq.read_table(TaskPaths(one, TASK).episodes_table).to_pylist()
    objects = pq.read_table(TaskPaths(one, TASK).objects_table).to_pylist()
    ok = {e["episode"] for e in episodes if e["status"] == "ok"}
    assert table.num_rows == sum(1 for o in objects if o["episode"] in ok) and _finite(table)

    assert outcome("run", "pile_perception", "--task", TASK, "--root", one, "--workers", "0") == 0
    perception = read_parquet(TaskPaths(one, TASK).perception_table, PERCEPTION_V1)
    assert perception.num_rows > 0 and _finite(perception)
    assert set(perception.column("episode").to_pylist()) <= ok

    assert outcome("run", "stiction_plots", "--task", TASK, "--root", one) == 0
    plots = TaskPaths(one, TASK).plots_dir
    for name in ("manifold.png", "manifold.csv", "bound_vs_true.png", "bound_vs_true.csv"):
        assert (plots / name).stat().st_size > 0
    assert (plots / "manifold.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_stiction_on_a_task_without_piles_is_a_clear_error(tmp_path, outcome, capsys) -> None:
    root = _root(tmp_path)
    assert outcome("run", "stiction", "--task", "cuboid_placement", "--root", root, "--workers", "0") == 2
    assert "does not run on task 'cuboid_placement' (a placement task); it runs on piles" in capsys.readouterr().err
