"""What the benchmarks share: the machine's description, process figures, and a timed
``simulate`` + ``features`` run of one task on a fresh LocalCluster in a temporary root.

The benchmarks run as scripts (``python benchmarks/NAME.py``), so this module is imported
from their own folder.
"""

from __future__ import annotations

import contextlib
import os
import platform
import resource
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]


def machine() -> str:
    """Architecture, core count and Python of this machine, for the JSON figures."""
    return f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}"


def peak_rss_mb() -> float:
    """Peak resident memory of this process (MB); Linux reports KiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def cpu_s() -> float:
    """CPU time this process has used (user + system, s)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def write_params(root: Path, task: str, episodes: int, seed: int | None = None, **task_params: Any) -> None:
    """The repository's params.yaml with ``episodes`` (and ``task_params``) for ``task`` and
    ``simulate.seed`` if given, written to ``root``."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["tasks"].setdefault(task, {}).update(episodes=episodes, **task_params)
    if seed is not None:
        params["simulate"]["seed"] = seed
    (root / "params.yaml").write_text(yaml.safe_dump(params))


def sleep_setting(args) -> dict[str, float]:
    """The task parameter of a ``--sleep-tolerance`` option, empty when it was not given."""
    return {} if args.sleep_tolerance is None else {"sleep_tolerance_m_s": args.sleep_tolerance}


def sleep_tolerance(task: str, args) -> float:
    """The island-sleeping tolerance a run used (m/s): the option's, else params.yaml's (0: off)."""
    if args.sleep_tolerance is not None:
        return args.sleep_tolerance
    return float(yaml.safe_load((REPO / "params.yaml").read_text())["tasks"][task].get("sleep_tolerance_m_s", 0.0))


@dataclass
class SimulateRun:
    """Timings (s) and memory (MB) of :func:`simulate_and_features`; ``root`` holds its tables
    until the ``with`` block ends."""

    root: Path
    task: str
    episodes: int
    workers: int
    cluster_start_s: float = 0.0
    simulate_s: float = 0.0
    features_s: float = 0.0
    wall_s: float = 0.0
    worker_cpu_s: float = 0.0
    worker_peak_rss_mb: float = 0.0

    def figures(self) -> dict[str, Any]:
        """The JSON figures every simulate benchmark reports."""
        return {
            "task": self.task, "episodes": self.episodes, "workers": self.workers,
            "wall_s": round(self.wall_s, 2), "cluster_start_s": round(self.cluster_start_s, 2),
            "simulate_s": round(self.simulate_s, 2), "features_s": round(self.features_s, 2),
            "episodes_per_s": round(self.episodes / self.wall_s, 1),
            "simulate_episodes_per_s": round(self.episodes / self.simulate_s, 1),
            # CPU the workers spent simulating: unlike the wall time, other work on the machine barely changes it
            "worker_cpu_s": round(self.worker_cpu_s, 2),
            "episodes_per_worker_cpu_s": round(self.episodes / self.worker_cpu_s, 1) if self.worker_cpu_s else None,
            "worker_peak_rss_mb": round(self.worker_peak_rss_mb, 1), "client_peak_rss_mb": round(peak_rss_mb(), 1),
            "load_average_1min": round(os.getloadavg()[0], 2),  # other work on the machine slows the figure
            "machine": machine(),
        }


@contextlib.contextmanager
def simulate_and_features(task: str, episodes: int, workers: int, seed: int | None = None,
                          simulate_set: tuple[str, ...] = (), **task_params: Any) -> Iterator[SimulateRun]:
    """Run ``outcome run simulate`` on a LocalCluster of ``workers`` processes (its start is
    counted in the wall time) and then ``outcome run features``, in a temporary project root.

    ``simulate_set``: extra ``--set KEY=VALUE`` overrides of the simulate run.
    """
    from distributed import Client

    from cli.main import main as outcome
    from pipeline.runner import local_cluster

    with tempfile.TemporaryDirectory() as tmp:
        run = SimulateRun(Path(tmp), task, episodes, workers)
        write_params(run.root, task, episodes, seed, **task_params)
        started = time.perf_counter()
        with local_cluster(workers) as cluster, Client(cluster) as client:
            run.cluster_start_s = time.perf_counter() - started
            cpu_before = sum(client.run(cpu_s).values())
            sim_started = time.perf_counter()
            overrides = [arg for item in simulate_set for arg in ("--set", item)]
            if outcome(["run", "simulate", "--task", task, "--root", str(run.root), "--scheduler", cluster.scheduler_address,
                        *overrides]):
                raise SystemExit("simulate failed")
            run.simulate_s = time.perf_counter() - sim_started
            run.worker_cpu_s = sum(client.run(cpu_s).values()) - cpu_before
            features_started = time.perf_counter()
            if outcome(["run", "features", "--task", task, "--root", str(run.root)]):
                raise SystemExit("features failed")
            run.features_s = time.perf_counter() - features_started
            run.wall_s = time.perf_counter() - started
            run.worker_peak_rss_mb = max(client.run(peak_rss_mb).values())
        yield run
