"""What a shard takes to its worker, and the checks that a worker can run it.

A worker of an external cluster (``dask worker`` on another machine, a SLURM job) needs the
project's Python packages, at the submitting side's versions, and nothing else: no
checkout, no shared file system, no particular working directory.

- :func:`check_workers` asks every worker for its environment
  (:func:`pipeline.worker_probe.environment`) before the first shard is submitted, and
  raises a :class:`StageError` naming each worker whose Python, package versions or
  project code differ, and how.
- :class:`OnWorker` wraps a stage's shard function: on the worker it checks the same once
  per process (a worker that joins later), materialises the shipped folders
  (:mod:`pipeline.shipping`) and runs the shard with relative settings taken from the
  submitting side's working directory and its paths localised.
"""

from __future__ import annotations

import functools
import importlib.metadata
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from pipeline import worker_probe
from pipeline.errors import StageError
from pipeline.paths import relative_to
from pipeline.shipping import Bundle, shipped_to_here

R = TypeVar("R")
PROJECT_DISTRIBUTION = "outcome-factory"


@functools.cache
def runtime_distributions() -> tuple[str, ...]:
    """The distributions the project needs at run time (its requirements less the extras), and
    ``distributed``, sorted."""
    names = {"distributed"}
    for requirement in importlib.metadata.requires(PROJECT_DISTRIBUTION) or []:
        if "extra ==" in requirement:
            continue
        names.add(re.match(r"[A-Za-z0-9._-]+", requirement).group(0).lower())
    return tuple(sorted(names))


@functools.cache
def local_environment() -> dict[str, Any]:
    """This process's :func:`~pipeline.worker_probe.environment`: what every worker must match."""
    return worker_probe.environment(runtime_distributions(), worker_probe.PROJECT_PACKAGES)


def _mismatch(worker: str, lines: Sequence[str]) -> str:
    return f"  dask worker {worker}: " + "; ".join(lines)


def check_workers(client: Any) -> None:
    """Raise a :class:`StageError` naming every worker of ``client``'s cluster that would run the
    shards with another Python, other package versions or other project code (or none)."""
    import cloudpickle

    # By value: the probe must run on a worker that cannot import the project.
    cloudpickle.register_pickle_by_value(worker_probe)
    expected = local_environment()
    found = client.run(worker_probe.environment, runtime_distributions(), worker_probe.PROJECT_PACKAGES,
                       on_error="return")
    problems = []
    for worker, environment in sorted(found.items()):
        if isinstance(environment, BaseException):
            reason = f"cannot run the project's check ({type(environment).__name__}: {environment})"
            problems.append(_mismatch(worker, [reason]))
        elif lines := worker_probe.differences(expected, environment):
            problems.append(_mismatch(worker, lines))
    if problems:
        raise StageError(f"{len(problems)} dask worker(s) cannot run this stage as this process would; no shard "
                         f"was started:\n" + "\n".join(problems) +
                         f"\ninstall this revision of {PROJECT_DISTRIBUTION} and its packages on the workers")


@functools.cache
def _checked_here(expected_digest: str) -> list[str]:
    """The differences of this process's environment from the expected one (cached per digest)."""
    return worker_probe.differences(_EXPECTED[expected_digest], local_environment())


_EXPECTED: dict[str, dict[str, Any]] = {}


@dataclass(frozen=True)
class OnWorker(Generic[R]):
    """``fn`` as a worker runs it: its environment checked against ``expected``, ``files``'s
    folders materialised, relative settings taken from ``folder`` (the submitting process's
    working directory).

    Called as ``OnWorker(...)(shard, files)``; ``files`` comes as a separate argument so that
    dask ships the bundles once, as one task's result, rather than with every shard.
    """

    fn: Callable[[Any], R]
    folder: str
    expected: dict[str, Any]

    def __call__(self, shard: Any, files: Sequence[Bundle] = ()) -> R:
        digest = worker_probe.digest(self.expected)
        _EXPECTED.setdefault(digest, self.expected)
        if lines := _checked_here(digest):
            raise StageError("this worker cannot run the stage as the submitting process would: " + "; ".join(lines))
        with relative_to(self.folder), shipped_to_here(files):
            return self.fn(shard)


def same_files(files: Sequence[Bundle]) -> Sequence[Bundle]:
    """``files`` itself: the task whose result the shards take as their shipped folders."""
    return files
