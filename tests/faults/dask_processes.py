"""Real dask clusters for the tests: ``dask scheduler`` and ``dask worker`` as separate OS processes.

A worker runs in the folder it is given (an empty one, as on a machine without the
project's checkout), with this folder on its ``PYTHONPATH`` (the tests' shard functions)
and its own temporary directory when the test gives one.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
DASK = Path(sys.executable).parent / "dask"


def env(pythonpath: Sequence[Path] = (), **extra: str) -> dict[str, str]:
    """This process's environment with ``pythonpath`` and this folder first on ``PYTHONPATH``."""
    path = os.pathsep.join([*map(str, pythonpath), str(HERE), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path, **extra}


def wait_for(condition, what: str, timeout_s: float = 60.0, poll_s: float = 0.1):
    """The first true value of ``condition()``; an AssertionError naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = condition()
        if found:
            return found
        time.sleep(poll_s)
    raise AssertionError(f"no {what} within {timeout_s} s")


def stop(process: subprocess.Popen) -> None:
    """End ``process`` (SIGTERM, then SIGKILL after 10 s) and reap it."""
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
                                "--scheduler-file", str(info)], cwd=folder, env=env(),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: info.exists() and info.stat().st_size, "scheduler file")
        yield json.loads(info.read_text())["address"]
    finally:
        stop(process)


def worker(address: str, cwd: Path, name: str | None = None, pythonpath: Sequence[Path] = (),
           wait: bool = True, **extra_env: str) -> subprocess.Popen:
    """A ``dask worker`` process (one thread, no nanny to restart it) in ``cwd``, joined to ``address``.

    ``wait``: return once the scheduler has a worker named ``name`` (any worker without a name).
    """
    args = [str(DASK), "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard"]
    process = subprocess.Popen([*args, *(["--name", name] if name else [])], cwd=cwd,
                               env=env(pythonpath, **extra_env), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if wait:
        from distributed import Client

        with Client(address, timeout="20s") as client:
            wait_for(lambda: any(name in (None, w["name"]) for w in client.scheduler_info()["workers"].values()),
                     f"worker {name or ''} on {address}")
    return process
