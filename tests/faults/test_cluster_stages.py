"""Every placement task's ``simulate`` and ``render`` on a real dask cluster.

A ``dask scheduler`` and two ``dask worker`` processes, each worker in an empty folder of
its own with its own temporary directory (no checkout, no assets, no params there):

- the datasets are byte-identical to an in-process run (``--workers 0``), also when one
  worker is killed (SIGKILL) while it runs a shard of the stage;
- a shard reads a task's assets from the copy shipped to its worker, not from the
  submitting side's folder;
- a worker with other project code fails the stage before any shard, naming itself and
  the file that differs.
"""

from __future__ import annotations

import contextlib
import shutil
import signal
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from pipeline.runner import RunnerOptions, make_shards, run_shards
from pipeline.shard_store import STORE_ENV
from pipeline.shipping import FILES_DIR, ShippedFolder
from tests.conftest import REPO
from tests.faults.dask_processes import scheduler, stop, wait_for, worker
from tests.faults.tiny_project import STAGES, TASKS, dataset_bytes, run_stage, tiny_root

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def no_shard_store(monkeypatch):
    """Every shard runs on the cluster: none is reused from an earlier run's store."""
    monkeypatch.setenv(STORE_ENV, "off")

@pytest.fixture(scope="module")
def local(tmp_path_factory) -> dict[str, bytes]:
    """The datasets of an in-process run of every task's simulate and render."""
    root = tiny_root(tmp_path_factory.mktemp("local"))
    for task in TASKS:
        for stage in STAGES:
            assert run_stage(root, stage, task, "--workers", "0") == 0, (stage, task)
    return dataset_bytes(root)


class Cluster:
    """A running scheduler and its worker processes, named ``w0``, ``w1``, ... (each in an empty
    folder of its own, with its own temporary directory)."""

    def __init__(self, address: str, folder: Path):
        self.address, self.folder = address, folder
        self.processes: dict[str, subprocess.Popen] = {}

    def start(self, wait: bool = True, **kwargs) -> str:
        name = f"w{len(self.processes)}"
        home, tmp = self.folder / name, self.folder / name / "tmp"
        tmp.mkdir(parents=True)
        self.processes[name] = worker(self.address, home, name=name, wait=wait, TMPDIR=str(tmp), **kwargs)
        return name

    def temp(self, name: str) -> Path:
        return self.folder / name / "tmp"

    def kill_during_next_shard(self) -> tuple[threading.Thread, list[str]]:
        """A thread that SIGKILLs the first worker seen running a shard, and the list it
        appends that worker's name to."""
        from distributed import Client

        killed: list[str] = []

        def kill() -> None:
            with Client(self.address, timeout="20s") as client:
                names = {a: w["name"] for a, w in client.scheduler_info()["workers"].items()}
                busy = wait_for(lambda: [a for a, keys in client.processing().items()
                                         if any(str(k).startswith("shard-") for k in keys)], "running shard",
                                poll_s=0.01)
                victim = self.processes[names[busy[0]]]
                victim.send_signal(signal.SIGKILL)
                victim.wait()
                killed.append(names[busy[0]])

        thread = threading.Thread(target=kill, daemon=True)
        thread.start()
        return thread, killed

    def stop(self) -> None:
        for process in self.processes.values():
            stop(process)


@contextlib.contextmanager
def cluster(folder: Path, workers: int = 2, **kwargs) -> Iterator[Cluster]:
    folder.mkdir(parents=True, exist_ok=True)
    with scheduler(folder) as address:
        running = Cluster(address, folder)
        try:
            for _ in range(workers):
                running.start(**kwargs)
            yield running
        finally:
            running.stop()


def test_every_task_on_a_cluster_gives_the_bytes_of_a_local_run_also_when_a_worker_dies(local, tmp_path):
    calm, killed = tiny_root(tmp_path / "calm"), tiny_root(tmp_path / "killed")
    with cluster(tmp_path / "cluster") as running:
        for task in TASKS:
            for stage in STAGES:
                assert run_stage(calm, stage, task, "--scheduler", running.address) == 0, (stage, task)
        assert dataset_bytes(calm) == local
        # The YCB tasks' shards read the assets shipped to the workers, under each one's temporary directory.
        assert any((running.temp(name) / FILES_DIR).is_dir() for name in running.processes)
        for task in TASKS:
            for stage in STAGES:
                killer, victims = running.kill_during_next_shard()
                assert run_stage(killed, stage, task, "--scheduler", running.address) == 0, (stage, task)
                killer.join(timeout=5)
                assert victims, f"no worker was seen running a shard of {stage} {task}"
                running.start(wait=False)  # a replacement, joining while the next stage runs
    assert dataset_bytes(killed) == local


def test_a_shard_reads_the_shipped_copy_of_a_folder_not_the_submitting_sides(tmp_path):
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from slow_work import asset_folder_of

    root = tiny_root(tmp_path / "here")
    shipped = (ShippedFolder(root / "assets" / "ycb", ("*/meta.json", "*/collision_*.obj")),)
    with cluster(tmp_path / "cluster", workers=1) as running, contextlib.chdir(root):
        options = RunnerOptions(scheduler=running.address, retries=0, folders=shipped)
        [(_, (folder, meta))] = list(run_shards(asset_folder_of, make_shards(1, 1), options, "assets"))
    assert Path(folder).is_relative_to(running.temp("w0") / FILES_DIR)
    assert meta == (root / "assets" / "ycb" / "006_mustard_bottle" / "meta.json").read_bytes()


def test_a_worker_with_other_project_code_fails_the_stage_before_any_shard(tmp_path, capsys):
    other = tmp_path / "other"  # a copy of the project's packages, first on the worker's path
    for package in ("cli", "pipeline", "schemas", "stages"):
        shutil.copytree(REPO / package, other / package, ignore=shutil.ignore_patterns("__pycache__"))
    source = other / "stages" / "tasks" / "episodes.py"  # what a simulate shard runs
    original = source.read_bytes()
    root = tiny_root(tmp_path / "root")
    episodes = root / "datasets" / "cuboid_placement" / "episodes"
    with cluster(tmp_path / "cluster", workers=1, pythonpath=[other]) as running:
        assert run_stage(root, "simulate", "cuboid_placement", "--scheduler", running.address) == 0  # the same code
        shutil.rmtree(episodes)
        source.write_bytes(original + b"# another revision\n")
        changed = run_stage(root, "simulate", "cuboid_placement", "--scheduler", running.address)
        changed_message = capsys.readouterr().err
        source.write_bytes(original)  # the same bytes again, but not what the worker imported
        stale = run_stage(root, "simulate", "cuboid_placement", "--scheduler", running.address)
        stale_message = capsys.readouterr().err
    for status, message in ((changed, changed_message), (stale, stale_message)):
        assert status == 2, message
        assert "no shard was started" in message and "dask worker tcp://127.0.0.1:" in message, message
    assert "stages/tasks/episodes.py differs" in changed_message, changed_message
    assert "module stages.tasks.episodes changed on disk since the worker started" in stale_message, stale_message
    assert not episodes.exists()
