"""Shard episodes and map them over a dask cluster.

By default a stage starts a :class:`dask.distributed.LocalCluster` of processes, one per
core and one thread each (MuJoCo and numpy work stay single-threaded). ``--scheduler
ADDRESS`` or the ``DASK_SCHEDULER_ADDRESS`` environment variable runs the same stage on
an existing cluster instead, ``--cluster slurm`` one of SLURM jobs (:mod:`pipeline.clusters`).
Workers need no checkout and no shared file system: the shards carry what they read
(:mod:`pipeline.shipping`), and every worker's Python, packages and project code are checked
against this process's before the first shard (:mod:`pipeline.workers`). ``--workers 0`` (or ``OUTCOME_WORKERS=0``) runs the shards
in this process, for debugging with a plain traceback.

Cluster faults: a scheduler address is checked before any work (``tcp://HOST:PORT``), and
a stage whose cluster has had no worker for ``no_workers_timeout_s`` (``--no-workers-timeout``,
``OUTCOME_NO_WORKERS_TIMEOUT``, default 300 s; an execution setting, not a dataset
parameter, so it is not in ``params.yaml``) stops with a :class:`StageError` naming the
scheduler and the shards still pending, instead of waiting for workers that never come.

Determinism: an episode's randomness depends only on (global seed, task, episode index)
(:func:`episode_rng`), never on the shard or worker that runs it, and results are put
back in shard order, so a dataset is identical whatever the shard size, worker count or
scheduler.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import re
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from pipeline.clusters import jobqueue_cluster, wait_for_a_worker
from pipeline.errors import ConfigError, StageError
from pipeline.shipping import ShippedFolder, bundles
from pipeline.workers import OnWorker, check_workers, local_environment, same_files

R = TypeVar("R")

SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
WORKERS_ENV = "OUTCOME_WORKERS"  # default worker count when --workers is not given (0: in-process)
NO_WORKERS_TIMEOUT_ENV = "OUTCOME_NO_WORKERS_TIMEOUT"  # seconds without any worker before a stage fails
NO_WORKERS_TIMEOUT_S = 300.0
SCHEDULER_FORMAT = "tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786)"
# What distributed.comm accepts: an optional protocol, a host name, IPv4 or [IPv6] address, and a port.
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:[A-Za-z0-9_.-]+|\[[0-9A-Fa-f:.]+\]):[0-9]{1,5}$")


def check_scheduler_address(address: str, source: str) -> str:
    """``address`` if it has the form of a dask scheduler address; a :class:`ConfigError` naming
    ``source`` (``--scheduler`` or the environment variable) and the expected form otherwise."""
    text = address.strip()
    port = text.rsplit(":", 1)[-1]
    if not _ADDRESS.match(text) or not 0 < int(port) < 65536:
        raise ConfigError(f"{source} {address!r}: not a dask scheduler address; expected {SCHEDULER_FORMAT}")
    return text


@dataclass(frozen=True)
class Shard:
    """A contiguous block of episode indices ``[start, stop)``."""

    index: int
    start: int
    stop: int

    @property
    def episodes(self) -> range:
        return range(self.start, self.stop)

    def describe(self) -> str:
        return f"shard {self.index} (episodes {self.start}..{self.stop - 1})"


def make_shards(n_items: int, shard_size: int) -> list[Shard]:
    """Split ``range(n_items)`` into shards of ``shard_size`` (the last may be shorter)."""
    if n_items < 0 or shard_size < 1:
        raise ConfigError(f"cannot shard {n_items} items into shards of {shard_size}")
    return [
        Shard(i, start, min(start + shard_size, n_items))
        for i, start in enumerate(range(0, n_items, shard_size))
    ]


ENRICHED_FIRST_EPISODE = 1_000_000_000
"""The episode id of stage ``enrich``'s first extra episode (extra episode ``k`` is recorded as
``ENRICHED_FIRST_EPISODE + k``), above any nominal dataset's ``tasks.<task>.episodes``."""


def task_key(task: str) -> int:
    """A stable 32-bit integer for a task name (Python's ``hash`` is salted per process)."""
    return int.from_bytes(hashlib.sha256(task.encode()).digest()[:4], "little")


def episode_seed(seed: int, task: str, episode: int) -> np.random.SeedSequence:
    """The seed sequence of one episode: a function of (global seed, task, episode) only."""
    return np.random.SeedSequence([seed, task_key(task), episode])


def episode_rng(seed: int, task: str, episode: int) -> np.random.Generator:
    """The random generator of one episode (PCG64)."""
    return np.random.Generator(np.random.PCG64(episode_seed(seed, task, episode)))


@dataclass(frozen=True)
class RunnerOptions:
    """How to execute shards: worker count (None: one per core; 0: in-process) or a scheduler."""

    workers: int | None = None
    scheduler: str | None = None
    retries: int = 2
    no_workers_timeout_s: float | None = None  # None: $OUTCOME_NO_WORKERS_TIMEOUT, else NO_WORKERS_TIMEOUT_S
    folders: tuple[ShippedFolder, ...] = ()  # what the shards read from files, shipped to the workers
    cluster: str | None = None  # a cluster this stage starts through dask-jobqueue: "slurm" (see pipeline.clusters)

    def resolved_scheduler(self) -> str | None:
        """The scheduler address (checked), or None for a local cluster or in-process run."""
        if self.scheduler:
            return check_scheduler_address(self.scheduler, "--scheduler")
        if os.environ.get(SCHEDULER_ENV):
            return check_scheduler_address(os.environ[SCHEDULER_ENV], f"${SCHEDULER_ENV}")
        return None

    def resolved_no_workers_timeout(self) -> float:
        """Seconds a cluster may have no worker before the stage fails."""
        value: float | str | None = self.no_workers_timeout_s
        source = "--no-workers-timeout"
        if value is None:
            value = os.environ.get(NO_WORKERS_TIMEOUT_ENV) or NO_WORKERS_TIMEOUT_S
            source = f"${NO_WORKERS_TIMEOUT_ENV}"
        try:
            seconds = float(value)
        except ValueError:
            seconds = float("nan")
        if not seconds > 0 or seconds == float("inf"):
            raise ConfigError(f"{source} {value!r}: expected a positive number of seconds")
        return seconds

    def resolved_workers(self) -> int:
        if self.workers is None:
            text = os.environ.get(WORKERS_ENV, "")
            if not text:
                return os.cpu_count() or 1
            try:
                return max(0, int(text))
            except ValueError:
                raise ConfigError(f"{WORKERS_ENV}={text!r}: expected a worker count (0: in-process)") from None
        if self.workers < 0:
            raise ConfigError(f"--workers {self.workers}: expected 0 (in-process) or a positive count")
        return self.workers


@contextlib.contextmanager
def local_cluster(n_workers: int, dashboard_address: str | None = None,
                  no_workers_timeout_s: float | None = None) -> Iterator[Any]:
    """A LocalCluster of ``n_workers`` processes with one thread each, as the stages use it.

    Benchmarks start theirs here too, so they time the same set-up. ``no_workers_timeout_s``:
    the scheduler's ``distributed.scheduler.no-workers-timeout`` (tasks fail after so long
    without a worker that could run them).
    """
    import dask
    from distributed import LocalCluster

    # dask's statistical profiler samples every worker's stack each 10 ms, which costs
    # a noticeable share of a render frame's CPU (docs/performance.md); the factory never reads those profiles.
    config: dict[str, Any] = {"distributed.worker.profile.enabled": False}
    if no_workers_timeout_s is not None:
        config["distributed.scheduler.no-workers-timeout"] = f"{no_workers_timeout_s}s"
    with dask.config.set(config), LocalCluster(
        n_workers=n_workers, threads_per_worker=1, processes=True,
        dashboard_address=dashboard_address, silence_logs=logging.ERROR,
    ) as cluster:
        yield cluster


@contextlib.contextmanager
def dask_client(options: RunnerOptions) -> Iterator[Any]:
    """A dask client on the configured scheduler, on a cluster of batch jobs (``options.cluster``)
    or on a fresh LocalCluster of processes."""
    from distributed import Client

    address = options.resolved_scheduler()
    if address:
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError) as error:
            raise StageError(f"cannot reach the dask scheduler at {address!r}: {error}; expected a running "
                             f"scheduler at {SCHEDULER_FORMAT} (start one with 'dask scheduler')") from None
        with client:
            yield client
        return
    timeout = options.resolved_no_workers_timeout()
    if options.cluster:
        with jobqueue_cluster(options.cluster, options.workers or 1, timeout) as cluster, Client(cluster) as client:
            wait_for_a_worker(client, options.cluster, timeout)
            yield client
        return
    with local_cluster(options.resolved_workers(), no_workers_timeout_s=timeout) as cluster, Client(cluster) as client:
        yield client


def _progress(console: Console) -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    )


def run_shards(
    fn: Callable[[Shard], R],
    shards: Sequence[Shard],
    options: RunnerOptions,
    description: str,
    console: Console | None = None,
) -> Iterator[tuple[Shard, R]]:
    """Run ``fn`` on every shard and yield ``(shard, result)`` as shards complete.

    A failing shard is retried ``options.retries`` times; shards that still fail are
    reported together, with their episode ranges and errors, in one :class:`StageError`
    raised after every other shard has finished.
    """
    console = console or Console(stderr=True)
    failures: list[str] = []
    total = sum(len(s.episodes) for s in shards)
    with _progress(console) as progress:
        bar = progress.add_task(description, total=total)
        if options.resolved_scheduler() is None and not options.cluster and options.resolved_workers() == 0:
            for shard in shards:
                result = _run_inline(fn, shard, options.retries, failures)
                progress.advance(bar, len(shard.episodes))
                if result is not _FAILED:
                    yield shard, result
        else:
            yield from _run_dask(fn, shards, options, failures, lambda n: progress.advance(bar, n))
    if failures:
        raise StageError(f"{len(failures)} shard(s) failed after {options.retries} retries:\n" + "\n".join(failures))


_FAILED = object()


def _run_inline(fn: Callable[[Shard], R], shard: Shard, retries: int, failures: list[str]) -> Any:
    for attempt in range(retries + 1):
        try:
            return fn(shard)
        except Exception as error:  # noqa: BLE001 - recorded, retried, then reported with ids
            if attempt == retries:
                failures.append(f"  {shard.describe()}: {type(error).__name__}: {error}")
    return _FAILED


def _run_dask(
    fn: Callable[[Shard], R],
    shards: Sequence[Shard],
    options: RunnerOptions,
    failures: list[str],
    advance: Callable[[int], None],
) -> Iterator[tuple[Shard, R]]:
    shipped = bundles(options.folders)  # a missing folder fails here, before the cluster starts
    with dask_client(options) as client, warnings.catch_warnings():
        # Some shards carry their input bytes (a 20 MB depth file), so that a remote
        # scheduler needs no shared file system; dask warns about each such large graph.
        warnings.filterwarnings("ignore", message="Sending large graph", category=UserWarning)
        check_workers(client)  # a worker that would compute other bytes fails the stage before any shard
        # A worker's working directory and file system are not this one's: the shards take the
        # submitting side's folder for relative settings and the files they read with them.
        fn = OnWorker(fn, os.getcwd(), local_environment())
        tag = f"{os.getpid()}-{id(fn)}"
        # One task holds the shipped files: dask copies its result to each worker once, and
        # recomputes it from the graph when the worker holding it is lost.
        files = client.submit(same_files, shipped, key=f"shipped-files-{tag}", pure=False)
        futures = {
            client.submit(fn, shard, files, key=f"shard-{shard.index}-{tag}", retries=options.retries,
                          pure=False): shard
            for shard in shards
        }
        timeout = options.resolved_no_workers_timeout()
        for future in _completed(client, futures, timeout):
            shard = futures.pop(future)
            advance(len(shard.episodes))
            if future.status == "error":
                error = future.exception()
                failures.append(f"  {shard.describe()}: {type(error).__name__}: {error}")
                continue
            result = future.result()
            future.release()
            yield shard, result


def _completed(client: Any, futures: dict[Any, Shard], timeout_s: float) -> Iterator[Any]:
    """``futures`` as they complete; a :class:`StageError` naming the scheduler and the pending
    shards once the cluster has had no worker for ``timeout_s`` (dask would wait for ever)."""
    from distributed import wait

    poll_s = min(1.0, timeout_s / 4)
    pending = set(futures)
    no_workers_since: float | None = None
    while pending:
        try:
            done, pending = wait(pending, timeout=poll_s, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        if done:
            no_workers_since = None
            yield from sorted(done, key=lambda f: futures[f].index)
            continue
        if client.scheduler_info(n_workers=1)["workers"]:
            no_workers_since = None
        elif no_workers_since is None:
            no_workers_since = time.monotonic()
        elif time.monotonic() - no_workers_since >= timeout_s:
            left = sorted((futures[f] for f in pending), key=lambda s: s.index)
            client.cancel(list(pending))
            raise StageError(
                f"the dask cluster at {client.scheduler.address} has had no worker for {timeout_s:g} s "
                f"(--no-workers-timeout, ${NO_WORKERS_TIMEOUT_ENV}); {len(left)} shard(s) pending: "
                f"{', '.join(s.describe() for s in left)}. Start workers (dask worker ADDRESS) and run the stage again")
