"""Pictures of corrective actions: one per task, a failure mode's placement before and after
its recommended primitive, written as ``docs/actions_<task>.png``.

For each task with ``datasets/<task>/actions/summary.json`` under ``--root``, the mode is
the largest one whose recommended primitive succeeds at least once; the placement is its
first drawn placement (trials table order) with a successful trial of that primitive, and
that trial is rerun with its own generator (the stage's ``trial_rng``), so the "after"
picture is the state the trials table judged. Both scenes are drawn by MuJoCo's renderer
(headless, ``MUJOCO_GL=egl``) from one camera, the judged object orange as in the
labellers' scene pictures (:mod:`cli.scene_pictures`), the camera closer than theirs so
that a stack's boxes show.

Usage: ``MUJOCO_GL=egl python scripts/action_pictures.py --root ROOT [--task TASK ...] [--out docs]``.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pyarrow.parquet as pq

from cli.scene_pictures import HIGHLIGHT_RGBA
from pipeline.paths import TaskPaths
from stages.actions import PRIMITIVES
from stages.actions.checks import primitive_params
from stages.actions.trial import run_trial
from stages.catalogue import load_project_params, task_params
from stages.modes.actions import trial_rng
from stages.tasks import TASKS

WIDTH, HEIGHT = 320, 240
CAPTION_PX = 22


def _camera(episode: dict, rows: list[dict], after: list[dict], judged: int) -> mujoco.MjvCamera:
    """One camera for both pictures: above and to the side of the container's centre and every
    object before and after, as close as frames them all (world frame, m, deg). A task
    without container walls (stacking: a virtual workspace) frames only the objects."""
    centre = [episode["container_x_m"], episode["container_y_m"], 0.0]
    points = np.array([centre, *([r["final_x_m"], r["final_y_m"], r["final_z_m"]] for r in (*rows, *after))])
    target = (points.min(axis=0) + points.max(axis=0)) / 2
    walls = episode["wall_thickness_m"] > 0
    margin = max(episode["container_inner_x_m"], episode["container_inner_y_m"]) / 2 if walls else 0.12
    radius = float(np.linalg.norm(points - target, axis=1).max()) + margin
    camera = mujoco.MjvCamera()
    camera.lookat[:] = target
    camera.distance = 2.4 * radius
    camera.elevation = -55.0
    camera.azimuth = math.degrees(episode["container_yaw_rad"]) + 35.0
    return camera


def _render(task, physics, episode: dict, rows: list[dict], judged: int, camera: mujoco.MjvCamera) -> np.ndarray:
    """RGB image (HEIGHT, WIDTH, 3) uint8 of the scene of ``rows`` at rest, object ``judged`` orange."""
    model, data = task.final_scene(episode, rows, physics)
    model.geom_rgba[model.geom_bodyid == model.body(f"o{judged}").id] = HIGHLIGHT_RGBA
    with mujoco.Renderer(model, HEIGHT, WIDTH) as renderer:
        renderer.update_scene(data, camera)
        return renderer.render().copy()


def _caption(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` (RGB) with a white strip above it holding ``text``."""
    strip = np.full((CAPTION_PX, image.shape[1], 3), 255, dtype=np.uint8)
    cv2.putText(strip, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([strip, image])


def _choice(summary: dict, trials: list[dict]) -> tuple[dict, dict] | None:
    """(mode entry, successful trial row) for the picture, or None where no recommended primitive succeeded."""
    for mode in sorted(summary["modes"], key=lambda m: -m["size"]):
        name = mode["recommended"]
        hit = next((t for t in trials if t["mode"] == mode["key"] and t["primitive"] == name and t["success"]), None)
        if hit is not None:
            return mode, hit
    return None


def picture(root: Path, task_name: str, params, out: Path) -> Path | None:
    """Write ``out/actions_<task>.png`` for one task; its path, or None where there is nothing to show."""
    paths = TaskPaths(root, task_name)
    summary = json.loads((paths.actions_dir / "summary.json").read_text())
    trials = pq.read_table(paths.actions_dir / "trials.parquet").to_pylist()
    chosen = _choice(summary, trials)
    if chosen is None:
        return None
    mode, hit = chosen
    task, physics = TASKS.get(task_name), params.simulate.physics
    episode = next(r for r in pq.read_table(paths.episodes_table).to_pylist() if r["episode"] == hit["episode"])
    objects: dict[int, list[dict]] = defaultdict(list)
    for row in pq.read_table(paths.objects_table, filters=[("episode", "=", hit["episode"])]).to_pylist():
        objects[row["episode"]].append(row)
    rows = sorted(objects[hit["episode"]], key=lambda o: o["object"])
    judged = [r["object"] for r in rows].index(hit["object"])
    primitive = PRIMITIVES.get(hit["primitive"])
    chosen_params = primitive_params(params.actions.primitives)[primitive.name]
    rng = trial_rng(params.simulate.seed, task_name, hit["episode"], hit["object"], primitive.name, hit["trial"])
    result = run_trial(task, task_params(params, task_name), physics, episode, rows, judged, primitive, chosen_params,
                       rng, params.features.bounds_tolerance_m)
    if result.status != "ok" or not result.success:
        raise RuntimeError(f"{task_name} {hit['placement']} trial {hit['trial']}: the rerun does not repeat the "
                           f"table's success (status {result.status}, success {result.success})")
    camera = _camera(episode, rows, result.objects, judged)
    figure = next(f for f in mode["primitives"] if f["primitive"] == primitive.name)
    before = _caption(_render(task, physics, episode, rows, judged, camera), f"{task_name}: {mode['key']}")
    after = _caption(_render(task, physics, episode, result.objects, judged, camera),
                     f"after {primitive.name} ({figure['p_success']:.0%} of {figure['judged']} trials)")
    image = np.concatenate([before, np.full((before.shape[0], 4, 3), 255, dtype=np.uint8), after], axis=1)
    path = out / f"actions_{task_name}.png"
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    path.write_bytes(encoded.tobytes())
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, required=True, help="project root with datasets/<task>/actions")
    parser.add_argument("--task", action="append", help="task (repeatable); default: every task with actions")
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder of the PNGs")
    args = parser.parse_args()
    params = load_project_params(args.root / "params.yaml")
    names = args.task or [t for t in TASKS.names() if (TaskPaths(args.root, t).actions_dir / "summary.json").exists()]
    args.out.mkdir(parents=True, exist_ok=True)
    for name in names:
        path = picture(args.root, name, params, args.out)
        print(f"{name}: {path if path else 'no recommended primitive succeeded: no picture'}")


if __name__ == "__main__":
    main()
