"""Faults of an external dask cluster, with real scheduler and worker processes.

- Every worker dies (SIGKILL): the stage fails within ``--no-workers-timeout`` with a
  :class:`StageError` naming the scheduler and the shards still pending, instead of waiting.
- A worker started in another working directory: a relative ``assets_dir`` still finds the
  submitting side's folder, and the dataset is byte-identical to an in-process run.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from pipeline.errors import StageError
from pipeline.runner import RunnerOptions, make_shards, run_shards
from pipeline.shard_store import STORE_ENV
from tests.conftest import REPO, write_params
from tests.faults.dask_processes import HERE, env, scheduler, stop, wait_for, worker

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def no_shard_store(monkeypatch):
    """Every shard runs on the cluster: none is reused from an earlier run's store."""
    monkeypatch.setenv(STORE_ENV, "off")


def test_a_cluster_without_workers_fails_naming_the_scheduler_and_the_pending_shards(tmp_path):
    sys.path.insert(0, str(HERE))
    from slow_work import STARTED_ENV, sleeping_shard

    started = tmp_path / "started"
    started.mkdir()
    with scheduler(tmp_path) as address:
        process = worker(address, tmp_path, **{STARTED_ENV: str(started)})
        try:
            shards = make_shards(6, 2)
            options = RunnerOptions(scheduler=address, retries=0, no_workers_timeout_s=3)
            results = run_shards(sleeping_shard, shards, options, "sleeping")
            killed_at: list[float] = []

            def kill_once_a_shard_runs() -> None:
                wait_for(lambda: any(started.iterdir()), "started shard")
                process.send_signal(signal.SIGKILL)
                process.wait()
                killed_at.append(time.monotonic())

            killer = threading.Thread(target=kill_once_a_shard_runs)
            killer.start()
            with pytest.raises(StageError) as error:
                list(results)
            failed_at = time.monotonic()
            killer.join()
        finally:
            stop(process)
    message = str(error.value)
    assert address in message and "no worker for 3 s" in message
    assert "3 shard(s) pending: shard 0 (episodes 0..1), shard 1 (episodes 2..3), shard 2 (episodes 4..5)" in message
    assert 3 <= failed_at - killed_at[0] < 10


def _clutter_root(root: Path) -> Path:
    """A project whose clutter_placement reads the assets through the relative setting ``assets/ycb``."""
    params = yaml.safe_load(write_params(root).read_text())
    params["tasks"]["clutter_placement"].update({"episodes": 4, "assets_dir": "assets/ycb"})
    params["simulate"]["shard_episodes"] = 2
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    (root / "assets").symlink_to(REPO / "assets")
    return root


def _simulate(root: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.main", "run", "simulate", "--task", "clutter_placement",
                           "--root", str(root), *args], cwd=root, env=env(), capture_output=True, text=True,
                          timeout=300, check=False)


def test_a_relative_assets_dir_is_found_by_a_worker_started_elsewhere(tmp_path):
    elsewhere = tmp_path / "elsewhere"  # the worker's working directory: no assets/ycb here
    elsewhere.mkdir()
    here, cluster = _clutter_root(tmp_path / "here"), _clutter_root(tmp_path / "cluster")
    inline = _simulate(here, "--workers", "0")
    assert inline.returncode == 0, inline.stderr
    with scheduler(tmp_path) as address:
        process = worker(address, elsewhere)
        try:
            remote = _simulate(cluster, "--scheduler", address)
        finally:
            stop(process)
    assert remote.returncode == 0, remote.stderr
    for name in ("episodes.parquet", "objects.parquet", "shard-00000.mcap", "shard-00001.mcap"):
        table = Path("datasets") / "clutter_placement" / "episodes" / name
        assert (cluster / table).read_bytes() == (here / table).read_bytes(), name
