"""Benchmark: how the dask runner scales, with the workers and with the dataset's size.

1. Throughput with 1 and 2 workers: ``simulate`` of ``--throughput-episodes`` cuboid_placement
   episodes (shards of 100) and ``render`` of ``--frames`` of them (shards of 20), each on a
   LocalCluster of that many processes started and warmed beforehand (not timed), the stages
   run in this process; the 1- and 2-worker datasets are checked to be byte-identical.
2. Cost per episode at each of ``--sizes`` (default 1,000, 10,000 and 100,000): ``outcome run
   simulate`` then ``outcome run features`` of cuboid_placement (params.yaml's shard size),
   each as a client process of its own on a 2-worker LocalCluster; its wall time (with the
   process's start and imports, about 3 s) and peak resident memory (the client's alone: the
   cluster runs in this process).

The last line of output is one JSON object.

    python benchmarks/scaling.py                                   # everything (100,000 episodes: about 20 min on 2 cores)
    python benchmarks/scaling.py --sizes 1000 10000 --frames 200   # shorter
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import REPO, cpu_s, machine, write_params

TASK = "cuboid_placement"


def _warm() -> None:
    """Import the stage modules on a worker, so the timed runs do not pay for it."""
    import open3d  # noqa: F401  (the Embree caster's; 2 to 3 s to import)

    import stages.imaging.render
    import stages.placement.simulate  # noqa: F401


def _high_water_mb(pid: int) -> float | None:
    """The peak resident memory of process ``pid`` so far (``VmHWM``, MB), None once it has gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _client(root: Path, stage: str, *args: str) -> tuple[float, float]:
    """Run ``outcome run STAGE`` as a process of its own; its wall time (s) and peak resident memory (MB).

    The peak is the process's own ``VmHWM``, read every 50 ms while it runs (the kernel's
    ``ru_maxrss`` of a child carries its parent's peak over the fork and exec).
    """
    command = [sys.executable, "-m", "cli.main", "run", stage, "--task", TASK, "--root", str(root), *args]
    peak = 0.0
    with tempfile.TemporaryFile() as stderr:
        started = time.perf_counter()
        process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=stderr)
        while process.poll() is None:
            peak = max(peak, _high_water_mb(process.pid) or 0.0)
            time.sleep(0.05)
        wall = time.perf_counter() - started
        if process.returncode:
            stderr.seek(0)
            raise SystemExit(f"{' '.join(command)} failed:\n{stderr.read().decode(errors='replace')[-2000:]}")
    return wall, peak


def _digest(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.iterdir() if p.is_file()):
        digest.update(path.name.encode() + path.read_bytes())
    return digest.hexdigest()


def _timed(root: Path, stage: str, *args: str) -> float:
    """Run ``outcome run STAGE`` in this process (its imports already paid for); its wall time (s)."""
    from cli.main import main as outcome

    started = time.perf_counter()
    if outcome(["run", stage, "--task", TASK, "--root", str(root), *args]):
        raise SystemExit(f"{stage} failed")
    return time.perf_counter() - started


def throughput(episodes: int, frames: int, workers: int) -> dict[str, float | str]:
    """Episodes/s of simulate and frames/s of render on a warm LocalCluster of ``workers``."""
    from distributed import Client

    import stages.imaging.render  # noqa: F401  (imported before the clock starts)
    from pipeline.runner import local_cluster

    with tempfile.TemporaryDirectory() as tmp:
        sim_root, render_root = Path(tmp) / "simulate", Path(tmp) / "render"
        for root, n in ((sim_root, episodes), (render_root, frames)):
            root.mkdir()
            write_params(root, TASK, n)
        with local_cluster(workers, dashboard_address=":0") as cluster, Client(cluster) as client:
            client.run(_warm)
            address = ["--scheduler", cluster.scheduler_address]
            timings = {}
            for stage, root, args in (("simulate", sim_root, ["--set", "simulate.shard_episodes=100"]),
                                      ("render_input", render_root, []),
                                      ("render", render_root, ["--set", "render.shard_episodes=20"])):
                workers_before, here_before = sum(client.run(cpu_s).values()), cpu_s()
                wall = _timed(root, "simulate" if stage == "render_input" else stage, *args, *address)
                timings[stage] = (wall, sum(client.run(cpu_s).values()) - workers_before, cpu_s() - here_before)
        figures: dict[str, float | str] = {"episodes_digest": _digest(sim_root / "datasets" / TASK / "episodes"),
                                           "depth_digest": _digest(render_root / "datasets" / TASK / "depth")}
    for stage, items in (("simulate", episodes), ("render", frames)):
        wall, worker_cpu, client_cpu = timings[stage]
        unit = "episodes" if stage == "simulate" else "frames"
        figures.update({
            f"{stage}_{unit}_per_s": round(items / wall, 1), f"{stage}_s": round(wall, 2),
            # CPU seconds: the workers' (parallel) and this process's (client and scheduler: serial);
            # unlike the wall time, other work on the machine barely changes them
            f"{stage}_worker_cpu_s": round(worker_cpu, 2), f"{stage}_client_cpu_s": round(client_cpu, 2),
        })
    return figures


def cost(episodes: int, workers: int) -> dict[str, float]:
    """Wall time and the client's peak memory of simulate + features at ``episodes`` episodes."""
    from distributed import Client

    from pipeline.runner import local_cluster

    with tempfile.TemporaryDirectory() as tmp, local_cluster(workers, dashboard_address=":0") as cluster, Client(cluster) as client:
        root = Path(tmp)
        write_params(root, TASK, episodes)
        client.run(_warm)
        simulate_s, simulate_mb = _client(root, "simulate", "--scheduler", cluster.scheduler_address)
        features_s, features_mb = _client(root, "features")
    wall = simulate_s + features_s
    return {
        "episodes": episodes, "wall_s": round(wall, 1), "ms_per_episode": round(1e3 * wall / episodes, 2),
        "simulate_s": round(simulate_s, 1), "features_s": round(features_s, 1),
        "simulate_client_peak_rss_mb": round(simulate_mb, 1), "features_client_peak_rss_mb": round(features_mb, 1),
    }


def _cpu_bound_speedup(one_worker: dict, stage: str) -> float:
    """The best speedup of 2 workers over 1 on two cores of their own, from a 1-worker run's CPU
    seconds W (workers) and C (client and scheduler, this process), the shards overlapping
    the client's work: 1 worker takes max(W, C), 2 take max(C, (W + C) / 2) (two cores for all)."""
    workers, client = one_worker[f"{stage}_worker_cpu_s"], one_worker[f"{stage}_client_cpu_s"]
    return round(max(workers, client) / max(client, (workers + client) / 2), 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--throughput-episodes", type=int, default=2000, help="episodes simulated per worker count (default 2000)")
    parser.add_argument("--frames", type=int, default=400, help="frames rendered per worker count (default 400)")
    parser.add_argument("--sizes", type=int, nargs="*", default=[1_000, 10_000, 100_000],
                        help="dataset sizes of the cost per episode (default: 1000 10000 100000; none: skip)")
    args = parser.parse_args()

    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    runs = {w: throughput(args.throughput_episodes, args.frames, w) for w in (1, 2)}
    if (runs[1]["episodes_digest"], runs[1]["depth_digest"]) != (runs[2]["episodes_digest"], runs[2]["depth_digest"]):
        raise SystemExit("1 and 2 workers gave different bytes")
    for w, run in runs.items():
        print(f"{w} worker(s): simulate {run['simulate_episodes_per_s']} episodes/s, render {run['render_frames_per_s']} frames/s")
    sizes = []
    for n in args.sizes:
        sizes.append(cost(n, 2))
        print(f"{n} episodes: {sizes[-1]['wall_s']} s ({sizes[-1]['ms_per_episode']} ms/episode), client peak "
              f"{sizes[-1]['simulate_client_peak_rss_mb']} MB (simulate), {sizes[-1]['features_client_peak_rss_mb']} MB (features)")
    figures = {
        "task": TASK, "started": started,
        "throughput_episodes": args.throughput_episodes, "frames": args.frames,
        **{f"{key}_{w}w": value for w, run in runs.items() for key, value in run.items() if not key.endswith("digest")},
        "simulate_speedup_2w": round(runs[2]["simulate_episodes_per_s"] / runs[1]["simulate_episodes_per_s"], 2),
        "render_speedup_2w": round(runs[2]["render_frames_per_s"] / runs[1]["render_frames_per_s"], 2),
        # What two cores of its own would give: the 1-worker run's CPU, its workers' share spread over two
        **{f"{stage}_speedup_2w_cpu_bound": _cpu_bound_speedup(runs[1], stage) for stage in ("simulate", "render")},
        "same_bytes_1w_2w": True, "sizes": sizes,
        "load_average_1min": round(os.getloadavg()[0], 2), "machine": machine(),
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
