"""Clusters a stage starts on a batch system, through dask-jobqueue: ``--cluster slurm``.

``outcome run STAGE --cluster slurm --workers N`` starts a dask scheduler in this process
and submits N SLURM jobs, each one dask worker with one thread, which connect back to it;
the jobs end with the stage. What the jobs ask for comes from dask's configuration, section
``jobqueue.slurm`` (``~/.config/dask/jobqueue.yaml`` or ``DASK_JOBQUEUE__SLURM__QUEUE=...``
environment variables: ``queue``, ``account``, ``walltime``, ``memory``,
``job-extra-directives``, ...); unset, a job asks for one core and :data:`DEFAULT_MEMORY`.
The jobs run this process's Python (``sys.executable``), so the nodes must see the same
installation (the usual shared software tree of a SLURM site); data is not read from it:
the shards ship what they read (:mod:`pipeline.shipping`).
"""

from __future__ import annotations

import contextlib
import logging
import shutil
import subprocess
from collections.abc import Iterator
from typing import Any

from pipeline.errors import ConfigError, StageError

CLUSTERS = ("slurm",)
_SUBMIT = {"slurm": "sbatch"}  # the command that submits a job
DEFAULT_MEMORY = "4GiB"  # per worker job, when jobqueue.slurm.memory is not configured
# dask's statistical profiler costs a share of every worker's CPU; the factory never reads it.
_PROLOGUE = "export DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False"


def check_cluster(name: str | None, scheduler: str | None, workers: int | None) -> str | None:
    """``name`` if it is a known cluster kind that can run with these options; a :class:`ConfigError`
    naming the option otherwise."""
    if name is None:
        return None
    if name not in CLUSTERS:
        raise ConfigError(f"--cluster {name!r}: expected one of {', '.join(CLUSTERS)}")
    if scheduler:
        raise ConfigError(f"--cluster {name} starts its own scheduler; drop --scheduler (or $DASK_SCHEDULER_ADDRESS)")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers} with --cluster {name}: expected the number of worker jobs, 1 or more")
    if shutil.which(_SUBMIT[name]) is None:
        raise ConfigError(f"--cluster {name}: no {_SUBMIT[name]} command on PATH; run the stage where jobs can be "
                          f"submitted (a SLURM login node)")
    return name


@contextlib.contextmanager
def jobqueue_cluster(name: str, jobs: int, no_workers_timeout_s: float) -> Iterator[Any]:
    """A dask-jobqueue cluster of ``jobs`` single-thread worker jobs, scaled up and waited for.

    Raises:
        StageError: dask-jobqueue is missing, the batch system would refuse the jobs (checked
            before any is submitted), or no job has started a worker within ``no_workers_timeout_s``.
    """
    import dask

    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:
        raise StageError("--cluster slurm needs the package dask-jobqueue (pip install dask-jobqueue)") from None
    config = dask.config.get(f"jobqueue.{name}")
    _check_submission(name, config)
    options: dict[str, Any] = {
        "cores": config.get("cores") or 1, "processes": config.get("processes") or 1,
        "memory": config.get("memory") or DEFAULT_MEMORY,
        "job_script_prologue": [*(config.get("job-script-prologue") or []), _PROLOGUE],
    }
    try:
        cluster = SLURMCluster(**options, silence_logs=logging.ERROR)
    except (OSError, RuntimeError, ValueError) as error:
        raise StageError(f"--cluster {name}: cannot start the cluster: {error}") from None
    with cluster:
        try:
            cluster.scale(jobs=jobs)
        except RuntimeError as error:  # sbatch's refusal, with its message
            raise StageError(f"--cluster {name}: the batch system refused the worker jobs: {error}") from None
        yield cluster


def _check_submission(name: str, config: dict[str, Any]) -> None:
    """A :class:`StageError` with the batch system's own words when it would refuse a job of the
    configured queue and account (``sbatch --test-only``: nothing is submitted)."""
    command = [_SUBMIT[name], "--test-only", "--wrap", "true"]
    if config.get("queue"):
        command += ["--partition", str(config["queue"])]
    if config.get("account"):
        command += ["--account", str(config["account"])]
    try:
        probe = subprocess.run(command, capture_output=True, text=True, timeout=90, check=False)
    except (OSError, subprocess.TimeoutExpired) as error:
        raise StageError(f"--cluster {name}: {' '.join(command)} failed: {error}") from None
    if probe.returncode:
        said = [line for line in probe.stderr.splitlines() if line.strip()]
        raise StageError(f"--cluster {name}: the batch system would refuse the worker jobs "
                         f"({' '.join(command)}: {said[-1] if said else f'exit status {probe.returncode}'})")


def wait_for_a_worker(client: Any, name: str, timeout_s: float) -> None:
    """Return once ``client``'s cluster has a worker; a :class:`StageError` after ``timeout_s``."""
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except TimeoutError:
        raise StageError(f"--cluster {name}: no worker job started within {timeout_s:g} s (--no-workers-timeout); "
                         f"check the queue (squeue) and the jobs' logs") from None
