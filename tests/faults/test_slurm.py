"""``--cluster slurm``: a stage's workers as SLURM jobs (dask-jobqueue), on a one-node cluster
that the test starts (:mod:`tests.faults.slurm`) and skips without; a batch system that would
refuse the jobs fails the stage before any is submitted."""

from __future__ import annotations

import contextlib
import shutil
import time
from pathlib import Path

import pytest

from tests.faults.slurm import slurm_cluster
from tests.faults.tiny_project import dataset_bytes, run_stage, tiny_root

pytestmark = pytest.mark.slow


def test_a_stage_on_slurm_jobs_gives_the_bytes_of_a_local_run(tmp_path, monkeypatch):
    import dask
    import dask_jobqueue  # noqa: F401 - its defaults enter dask's configuration first, outliving the set() below

    local, remote = tiny_root(tmp_path / "local"), tiny_root(tmp_path / "slurm")
    assert run_stage(local, "simulate", "clutter_placement", "--workers", "0") == 0
    logs = tmp_path / "job-logs"
    with slurm_cluster(tmp_path / "cluster") as env, contextlib.ExitStack() as stack:
        for name, value in env.items():
            monkeypatch.setenv(name, value)
        stack.enter_context(dask.config.set({"jobqueue.slurm.memory": "1GB", "jobqueue.slurm.log-directory": str(logs)}))
        status = run_stage(remote, "simulate", "clutter_placement", "--cluster", "slurm", "--workers", "2",
                           "--no-workers-timeout", "60")
    assert status == 0
    assert dataset_bytes(remote) == dataset_bytes(local)
    assert len(list(logs.glob("*.err"))) == 2  # two worker jobs ran, each logging there


def test_a_batch_system_that_would_refuse_the_jobs_fails_the_stage_at_once(tmp_path, monkeypatch, capsys):
    if shutil.which("sbatch") is None:
        pytest.skip("no sbatch (Debian: apt-get install slurm-client)")
    if Path("/etc/slurm/slurm.conf").exists():
        pytest.skip("/etc/slurm/slurm.conf: this machine belongs to a SLURM cluster, which may accept the jobs")
    monkeypatch.delenv("SLURM_CONF", raising=False)  # no configuration, no controller to ask
    root = tiny_root(tmp_path / "root")
    started = time.monotonic()
    status = run_stage(root, "simulate", "cuboid_placement", "--cluster", "slurm")
    message = capsys.readouterr().err
    assert status == 2 and time.monotonic() - started < 60
    assert "--cluster slurm: the batch system would refuse the worker jobs (sbatch --test-only" in message, message
    assert not (root / "datasets" / "cuboid_placement" / "episodes").exists()
