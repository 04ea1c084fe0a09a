"""Noise statistics and speed of the Kinect v1 sensor model.

Renders planes facing the camera at several distances through the full sensor model
(:func:`stages.depth.kinect.simulate_kinect`, every effect on) and measures, per
distance: the spacing of distinct depth values, the per-pixel standard deviation over
repeated frames, and the median patch-fit sigma of shared/real-depth's protocol, next
to the figures of the real Kinect frames and Nguyen et al.'s sigma_z(z). Then times the
sensor model plus ground-plane removal on a 640x480 scene (tilted ground plane seen
from 1 m with a few boxes), single process.

Prints a table, then, as the last line, one JSON object with the figures.

Usage: python benchmarks/noise_stats.py [--frames N] [--timing-frames N] [--seed S]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

DISTANCES_M = (1.0, 1.25, 1.5, 1.75, 2.0, 2.5)
# shared/real-depth/README.md: patch-fit median sigma (m) of the real frames per bin, and
# the quantisation law measured there.
REAL_PATCH_SIGMA_M = {(1.0, 1.25): 0.00180, (1.25, 1.5): 0.00264, (1.5, 2.0): 0.00366, (2.0, 2.5): 0.00530}
REAL_STEP_COEFF_PER_M = 2.85e-3


def _real_bin(z: float) -> tuple[float, float] | None:
    """The README depth bin holding z (the last bin includes its upper edge)."""
    for lo, hi in REAL_PATCH_SIGMA_M:
        if lo <= z < hi or z == hi == 2.5:
            return (lo, hi)
    return None


def render_scene(intrinsics, camera_height_m: float = 1.0, pitch_deg: float = 35.0) -> np.ndarray:
    """Ideal depth (m) of a ground plane with three boxes, camera pitched down.

    World frame: z up, camera at (0, 0, h) looking along +y, pitched down by
    ``pitch_deg``. Boxes are (centre x, y, half extents x, y, z, yaw), resting on z=0.
    """
    from stages.depth.camera import pixel_rays

    p = np.radians(pitch_deg)
    right, forward = np.array([1.0, 0.0, 0.0]), np.array([0.0, np.cos(p), -np.sin(p)])
    down = np.cross(forward, right)
    rot_wc = np.column_stack([right, down, forward])  # camera -> world
    origin = np.array([0.0, 0.0, camera_height_m])
    rays = pixel_rays(intrinsics).reshape(-1, 3).astype(np.float64) @ rot_wc.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t_best = np.where(rays[:, 2] < 0, -origin[2] / rays[:, 2], np.inf)
    boxes = [(-0.25, 1.6, 0.10, 0.15, 0.12, 0.3), (0.30, 1.9, 0.15, 0.10, 0.20, -0.5), (0.0, 2.6, 0.2, 0.2, 0.08, 0.0)]
    for cx, cy, hx, hy, hz, yaw in boxes:
        c, s = np.cos(yaw), np.sin(yaw)
        to_local = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        o = to_local @ (origin - np.array([cx, cy, hz]))
        dvec = rays @ to_local.T
        half = np.array([hx, hy, hz])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-half - o) / dvec, (half - o) / dvec
        t_near = np.nanmax(np.minimum(t1, t2), axis=1)
        t_far = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (t_near <= t_far) & (t_near > 0)
        t_best = np.where(hit & (t_near < t_best), t_near, t_best)
    depth = np.where(np.isfinite(t_best), t_best, np.nan)  # rays have unit z: t is depth
    return depth.reshape(intrinsics.shape).astype(np.float32)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=16, help="frames per distance for the statistics (default 16)")
    parser.add_argument("--timing-frames", type=int, default=100, help="frames timed for frames_per_s (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the numpy Generator (default 0)")
    parser.add_argument("--threads", type=int, default=1,
                        help="OpenCV / OpenMP threads for the timing (default 1: single-threaded)")
    args = parser.parse_args(argv)
    # Before Open3D is imported: its OpenMP pool reads this once.
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    import cv2

    from stages.depth.camera import Intrinsics
    from stages.depth.kinect import depth_step_m, nguyen_sigma_z, simulate_kinect
    from stages.depth.kinect_params import KinectParams
    from stages.depth.patch_stats import fit_patches, median_sigma_by_depth, quantisation_step
    from stages.depth.planes import PlaneRemovalParams, remove_ground_plane

    cv2.setNumThreads(args.threads)
    intr, params, rng = Intrinsics(), KinectParams(), np.random.default_rng(args.seed)
    rows = []
    for z in DISTANCES_M:
        plane = np.full(intr.shape, z, dtype=np.float32)
        frames = np.stack([simulate_kinect(plane, intr, params, rng) for _ in range(args.frames)])
        per_pixel = float(np.sqrt(np.nanmean(np.nanvar(frames, axis=0, ddof=1))))
        fits = [fit_patches(f, intr).sigma_m for f in frames[: min(4, args.frames)]]
        real_bin = _real_bin(z)
        rows.append({
            "z_m": z,
            "step_m": quantisation_step(frames),
            "model_step_m": float(depth_step_m(z, params)),
            "real_step_m": REAL_STEP_COEFF_PER_M * z * z,
            "per_pixel_std_m": per_pixel,
            "nguyen_sigma_m": float(nguyen_sigma_z(z)),
            "patch_sigma_m": float(np.median(np.concatenate(fits))),
            "real_bin_m": real_bin,
            "real_patch_sigma_m": REAL_PATCH_SIGMA_M[real_bin] if real_bin else None,
            "valid_fraction": float(np.isfinite(frames).mean()),
        })

    print(f"{'z m':>5} | {'step mm':>8} {'real':>6} | {'std mm':>7} {'Nguyen':>7} | {'patch mm':>8} {'real':>6} | valid")
    for r in rows:
        real = f"{r['real_patch_sigma_m'] * 1e3:6.2f}" if r["real_patch_sigma_m"] else "     -"  # bin holding z
        print(f"{r['z_m']:5.2f} | {r['step_m'] * 1e3:8.2f} {r['real_step_m'] * 1e3:6.2f} | "
              f"{r['per_pixel_std_m'] * 1e3:7.2f} {r['nguyen_sigma_m'] * 1e3:7.2f} | "
              f"{r['patch_sigma_m'] * 1e3:8.2f} {real} | {r['valid_fraction']:.3f}")

    # Like the real figures: patches of planes spread over each bin, pooled.
    per_bin = []
    for (lo, hi), real in REAL_PATCH_SIGMA_M.items():
        fits = [fit_patches(simulate_kinect(np.full(intr.shape, z, np.float32), intr, params, rng), intr)
                for z in np.linspace(lo, hi, 5, endpoint=False) + (hi - lo) / 10]
        synthetic = median_sigma_by_depth(fits, [(lo, hi)])[0]["median_sigma_m"]
        per_bin.append({"bin_m": [lo, hi], "patch_sigma_m": synthetic, "real_patch_sigma_m": real,
                        "ratio": synthetic / real})
    print("\npatch-fit median sigma per bin (planes spread over the bin) vs the real frames:")
    for b in per_bin:
        print(f"  {b['bin_m'][0]:.2f}-{b['bin_m'][1]:.2f} m: {b['patch_sigma_m'] * 1e3:.2f} mm vs "
              f"{b['real_patch_sigma_m'] * 1e3:.2f} mm (x{b['ratio']:.2f})")

    scene = render_scene(intr)
    plane_params = PlaneRemovalParams()
    for _ in range(3):  # warm caches and Open3D
        remove_ground_plane(simulate_kinect(scene, intr, params, rng), intr, plane_params)
    sensor_s, plane_s, removed = [], [], []
    load_before = os.getloadavg()[0]
    for _ in range(args.timing_frames):
        t0 = time.perf_counter()
        noisy = simulate_kinect(scene, intr, params, rng)
        t1 = time.perf_counter()
        result = remove_ground_plane(noisy, intr, plane_params)
        t2 = time.perf_counter()
        sensor_s.append(t1 - t0)
        plane_s.append(t2 - t1)
        removed.append(result.plane_mask.mean())
    total_s = np.add(sensor_s, plane_s)
    timing = {
        "frames_per_s": len(total_s) / float(total_s.sum()),
        # The median is robust to other processes stealing the cores for a while.
        "frames_per_s_median_frame": 1.0 / float(np.median(total_s)),
        "sensor_ms_per_frame": 1e3 * float(np.mean(sensor_s)),
        "sensor_ms_median": 1e3 * float(np.median(sensor_s)),
        "plane_removal_ms_per_frame": 1e3 * float(np.mean(plane_s)),
        "plane_removal_ms_median": 1e3 * float(np.median(plane_s)),
        "scene_valid_fraction": float(np.isfinite(noisy).mean()),
        "plane_removed_fraction": float(np.mean(removed)),
        "load_average_1min": load_before,
    }
    print(f"\nsensor model {timing['sensor_ms_per_frame']:.1f} ms + plane removal "
          f"{timing['plane_removal_ms_per_frame']:.1f} ms per 640x480 frame = {timing['frames_per_s']:.1f} frames/s "
          f"(median frame: {timing['frames_per_s_median_frame']:.1f} frames/s; 1 process, {args.threads} thread(s), "
          f"{os.cpu_count()} cores, load average {load_before:.2f} before timing)")
    summary = {
        "per_distance": rows,
        "per_bin": per_bin,
        **timing,
        "threads": args.threads,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
        "frames_per_distance": args.frames,
        "seed": args.seed,
    }
    print(json.dumps(summary, separators=(",", ":")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
