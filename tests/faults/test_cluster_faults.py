"""Faults of an external dask cluster, with real scheduler and worker processes.

- Every worker dies (SIGKILL): the stage fails within ``--no-workers-timeout`` with a
  :class:`StageError` naming the scheduler and the shards still pending, instead of waiting.
- A worker started in another working directory: a relative ``assets_dir`` still finds the
  submitting side's folder, and the dataset is byte-identical to an in-process run.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from pipeline.errors import StageError
from pipeline.runner import RunnerOptions, make_shards, run_shards
from tests.conftest import REPO, write_params

HERE = Path(__file__).resolve().parent
DASK = Path(sys.executable).parent / "dask"
pytestmark = pytest.mark.slow


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]), **extra}


def _wait_for(condition, what: str, timeout_s: float = 60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = condition()
        if found:
            return found
        time.sleep(0.1)
    raise AssertionError(f"no {what} within {timeout_s} s")


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@contextlib.contextmanager
def scheduler(folder: Path) -> Iterator[str]:
    """A ``dask scheduler`` process on a free port; yields its address."""
    if not DASK.exists():
        pytest.skip(f"{DASK}: no dask command in this environment")
    info = folder / "scheduler.json"
    process = subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                "--scheduler-file", str(info)], cwd=folder, env=_env(),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: info.exists() and info.stat().st_size, "scheduler file")
        yield json.loads(info.read_text())["address"]
    finally:
        _stop(process)


def worker(address: str, cwd: Path, **env: str) -> subprocess.Popen:
    """A ``dask worker`` process (one thread, no nanny to restart it) in ``cwd``, joined to ``address``."""
    process = subprocess.Popen([str(DASK), "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard"],
                               cwd=cwd, env=_env(**env), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    from distributed import Client

    with Client(address, timeout="20s") as client:
        client.wait_for_workers(1, timeout=60)
    return process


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
                _wait_for(lambda: any(started.iterdir()), "started shard")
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
            _stop(process)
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
                           "--root", str(root), *args], cwd=root, env=_env(), capture_output=True, text=True,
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
            _stop(process)
    assert remote.returncode == 0, remote.stderr
    for name in ("episodes.parquet", "objects.parquet", "shard-00000.mcap", "shard-00001.mcap"):
        table = Path("datasets") / "clutter_placement" / "episodes" / name
        assert (cluster / table).read_bytes() == (here / table).read_bytes(), name
