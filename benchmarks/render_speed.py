"""Benchmark: render and preprocess of cuboid_placement through the dask runner.

Simulates ``--episodes`` episodes in a temporary project root (in this process; not
timed), starts a LocalCluster of ``--workers`` processes (one thread each; its start-up
and the workers' imports are reported apart), then times ``outcome run render`` (full 640x480 frames, every
Kinect effect on, ground-plane removal, Parquet + MCAP written) and ``outcome run
preprocess`` (bitmap, crop, resize, Sobel) against it. Also times the per-frame steps in
this process, single-threaded, for the breakdown. The last line of output is one JSON
object.

    python benchmarks/render_speed.py                    # 400 episodes, 2 workers
    python benchmarks/render_speed.py --episodes 1000 --workers 2
    python benchmarks/render_speed.py --raycaster mujoco   # mj_multiRay instead of Embree
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def _cpu_s() -> float:
    """CPU seconds (user + system) this process has used."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _warm() -> None:
    """Import the stage modules on a worker, so the timed runs do not pay for it."""
    import open3d  # noqa: F401  (the Embree caster's; 2 to 3 s to import)

    import stages.imaging.preprocess  # noqa: F401
    import stages.imaging.render  # noqa: F401


def _breakdown(root: Path, frames: int) -> dict[str, float]:
    """Median milliseconds per frame of each render step, in this process."""
    import numpy as np
    import pyarrow.parquet as pq

    from pipeline.runner import episode_rng
    from stages.catalogue import load_project_params
    from stages.depth.kinect import simulate_kinect
    from stages.depth.planes import remove_ground_plane
    from stages.depth.raycast import raycast
    from stages.depth.viewpoint import sample_viewpoint
    from stages.tasks import TASKS

    params = load_project_params(root / "params.yaml")
    render, task = params.render, TASKS.get("cuboid_placement")
    own = params.tasks.cuboid_placement.render
    viewpoint, plane = own.viewpoint_within(render.viewpoint, "cuboid_placement"), own.plane_removal_within(render.plane_removal)
    episodes = pq.read_table(root / "datasets/cuboid_placement/episodes/episodes.parquet").to_pylist()[:frames]
    objects = pq.read_table(root / "datasets/cuboid_placement/episodes/objects.parquet").to_pylist()
    steps: dict[str, list[float]] = {"scene_ms": [], "raycast_ms": [], "kinect_ms": [], "plane_removal_ms": []}
    for row in episodes:
        t0 = time.perf_counter()
        model, data = task.final_scene(row, [o for o in objects if o["episode"] == row["episode"]], params.simulate.physics)
        centre = np.array([row["container_x_m"], row["container_y_m"], row["container_floor_z_m"] + row["container_height_m"] / 2])
        view = sample_viewpoint(viewpoint, centre, row["container_yaw_rad"], episode_rng(0, "camera", row["episode"]))
        t1 = time.perf_counter()
        cast = raycast(model, data, view.pose, render.intrinsics, render.max_depth_m, render.raycast_step_px,
                       backend=render.raycaster)
        t2 = time.perf_counter()
        measured = simulate_kinect(cast.depth_m, render.intrinsics, render.kinect, episode_rng(0, "kinect", row["episode"]))
        t3 = time.perf_counter()
        remove_ground_plane(measured, render.intrinsics, plane)
        t4 = time.perf_counter()
        for key, dt in zip(steps, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            steps[key].append(1e3 * dt)
    return {key: round(float(np.median(v)), 2) for key, v in steps.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=400, help="episodes to simulate and render (default 400)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2: the two-core target)")
    parser.add_argument("--shard-episodes", type=int, default=None,
                        help="render shard size (default: render.shard_episodes of params.yaml); preprocess "
                             "works one frames file at a time, so small shards cost it per-shard overhead")
    parser.add_argument("--raycaster", choices=("embree", "mujoco"), default=None,
                        help="render.raycaster (default: params.yaml's)")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # this process's own breakdown: single-threaded

    import cv2
    from distributed import Client

    from cli.main import main as outcome
    from pipeline.runner import local_cluster

    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        params = yaml.safe_load((REPO / "params.yaml").read_text())
        params["tasks"]["cuboid_placement"]["episodes"] = args.episodes
        if args.shard_episodes:
            params["render"]["shard_episodes"] = args.shard_episodes
        if args.raycaster:
            params["render"]["raycaster"] = args.raycaster
        (root / "params.yaml").write_text(yaml.safe_dump(params))
        base = ["--task", "cuboid_placement", "--root", str(root)]
        for stage in ("simulate", "features"):
            if outcome(["run", stage, *base, "--workers", "0"]):
                raise SystemExit(f"{stage} failed")
        started = time.perf_counter()
        with local_cluster(args.workers, dashboard_address=":0") as cluster, Client(cluster) as client:
            client.run(_warm)
            cluster_s = time.perf_counter() - started
            load_before = os.getloadavg()[0]
            timings, cpu, worker_cpu = {}, {}, {}
            for stage in ("render", "preprocess"):
                workers_before, client_before = sum(client.run(_cpu_s).values()), _cpu_s()
                t0 = time.perf_counter()
                if outcome(["run", stage, *base, "--scheduler", cluster.scheduler_address]):
                    raise SystemExit(f"{stage} failed")
                timings[stage] = time.perf_counter() - t0
                worker_cpu[stage] = sum(client.run(_cpu_s).values()) - workers_before
                cpu[stage] = worker_cpu[stage] + _cpu_s() - client_before
        import pyarrow.parquet as pq

        frames = sum(pq.read_metadata(p).num_rows for p in (root / "datasets/cuboid_placement/depth").glob("frames-*.parquet"))
        images = sum(pq.read_metadata(p).num_rows for p in (root / "datasets/cuboid_placement/preprocessed").glob("shard-*.parquet"))
        depth_mb = sum(p.stat().st_size for p in (root / "datasets/cuboid_placement/depth").iterdir()) / 1e6
        breakdown = _breakdown(root, min(frames, 60))
    figures = {
        "task": "cuboid_placement",
        "frames": frames,
        "workers": args.workers,
        "shard_episodes": params["render"]["shard_episodes"],
        "raycaster": params["render"].get("raycaster", "embree"),
        "width": params["render"].get("intrinsics", {}).get("width", 640),
        "height": params["render"].get("intrinsics", {}).get("height", 480),
        "cluster_start_s": round(cluster_s, 2),  # with the workers' imports
        "render_s": round(timings["render"], 2),
        "render_frames_per_s": round(frames / timings["render"], 1),
        # What two dedicated cores would reach: the CPU seconds of workers and client,
        # spread over the workers' cores (this machine is shared; see the load average).
        "render_frames_per_s_cpu_bound": round(frames / (cpu["render"] / args.workers), 1),
        "render_cpu_ms_per_frame": round(1e3 * cpu["render"] / frames, 1),
        "render_worker_cpu_ms_per_frame": round(1e3 * worker_cpu["render"] / frames, 1),
        "preprocess_s": round(timings["preprocess"], 2),
        "preprocess_images_per_s": round(images / timings["preprocess"], 1),
        "preprocess_images_per_s_cpu_bound": round(images / (cpu["preprocess"] / args.workers), 1),
        "preprocess_cpu_ms_per_image": round(1e3 * cpu["preprocess"] / images, 2),
        "preprocess_worker_cpu_ms_per_image": round(1e3 * worker_cpu["preprocess"] / images, 2),
        "load_average_1min_after": round(os.getloadavg()[0], 2),
        "depth_mb_per_frame": round(depth_mb / max(frames, 1), 3),
        "per_frame_single_process": breakdown,
        "load_average_1min_before": round(load_before, 2),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
    }
    print(f"render: {frames} frames in {timings['render']:.1f} s on {args.workers} workers = "
          f"{figures['render_frames_per_s']} frames/s; preprocess: {images} images in {timings['preprocess']:.2f} s = "
          f"{figures['preprocess_images_per_s']} images/s")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
