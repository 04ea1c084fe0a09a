"""Stage ``render``: a synthetic Kinect v1 depth frame of every episode's final scene (SPEC A5).

For each episode of ``datasets/<task>/episodes/`` that ended ``ok``: rebuild the scene at
rest (``Task.render_scene`` where a task has one, else ``Task.final_scene``), sample a viewpoint looking at the container
(:mod:`stages.depth.viewpoint`, from ``episode_rng(seed, task + ".camera", episode)``), ray
cast the ideal depth and the instance mask (:mod:`stages.depth.raycast`), apply the
Kinect model (:func:`stages.depth.kinect.simulate_kinect`, from its own generator
``episode_rng(seed, task + ".kinect", episode)``), and remove the ground plane by RANSAC
where the task's ``tasks.<task>.render.plane_removal`` says so (SPEC A5: on for the cuboid tasks).
``render.seed`` other than 0 renders the same episodes from other viewpoints with other
noise (streams ``task + ".<seed>.camera"`` and ``".<seed>.kinect"``), for a robustness test set.
A task that declares ``scene_before_release`` (the YCB tasks) gets a second depth image of
the same view just before the placement, as the robot's camera saw it before letting go.

Writes ``datasets/<task>/depth/``: ``frames-NNNNN.parquet`` (:data:`schemas.depth.FRAMES_V2`:
depth in uint16 millimetres with 0 = none, mask, intrinsics, world -> camera pose, plane,
flag) and ``frames-NNNNN.mcap`` (:data:`schemas.depth.FRAMES_MCAP_V2`) per shard of
``render.shard_episodes`` episodes. The shards follow from the params alone and each is
written under its own index, so the dataset is the same whatever the worker count.

Recipe: ``outcome run render --task cuboid_placement [--workers 2]``.
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.artefacts import read_parquet
from pipeline.atomic import staged_dir, write_bytes_atomic
from pipeline.errors import InputError
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import Shard, episode_rng, make_shards
from pipeline.shard_store import ShardStore, run_with_store
from pipeline.stage import StageContext
from schemas.depth import (
    FLAG_CAMERA_INSIDE,
    FLAG_NO_CONTAINER,
    FLAG_OK,
    FLAG_SEES_NOTHING,
    FLAGS,
    FRAMES_V2,
    MASK_CONTAINER,
)
from stages.depth.camera import Intrinsics
from stages.depth.container_frame import ContainerBox, outer_box_px
from stages.depth.planes import PlaneRemovalParams, remove_ground_plane
from stages.depth.raycast import RayCast, geom_labels, raycast
from stages.depth.shifts import Shift, box_depth, occluder_boxes
from stages.depth.viewpoint import CameraPose, Viewpoint, ViewpointParams, geom_containing, sample_viewpoint
from stages.imaging.depth_mcap import FrameView, frames_shard, parquet_bytes, worker_setup
from stages.imaging.measurement import Measurement, draw_measurement, measure
from stages.imaging.params import RenderParams
from stages.imaging.reuse import frame_keys, pack_frames, unpack_frames
from stages.tasks import TASKS
from stages.tasks.base import RenderScene, Task
from stages.tasks.physics import pose_at_rest
from stages.tasks.settings import RenderSettings

STAGE = "render"
SUMMARY_COLUMNS = ["flag", "valid_share", "plane_removed_share", "plane_error_deg"]


@dataclass(frozen=True, eq=False)
class FrameShard(Shard):
    """A shard of ``ok`` episodes with their table rows (``start``/``stop`` index the ok list)."""

    episode_rows: tuple = ()
    object_rows: tuple = ()  # per episode, a tuple of its object rows in object order

    def describe(self) -> str:
        ids = [row["episode"] for row in self.episode_rows]
        return f"shard {self.index} (episodes {ids[0]}..{ids[-1]})" if ids else f"shard {self.index} (empty)"


def container_box_px(episode: dict, viewpoint: Viewpoint, intr: Intrinsics) -> tuple[float, ...]:
    """(u_min, v_min, u_max, v_max) of the container's projected outer box, pixels.

    The whole image when a corner lies behind the camera.
    """
    return outer_box_px(ContainerBox.from_row(episode), episode["wall_thickness_m"], viewpoint.pose.rotation,
                        viewpoint.pose.position, intr)


def millimetres(depth_m: np.ndarray) -> np.ndarray:
    """float32 metres (NaN = none) to uint16 millimetres (0 = none), rounded.

    :func:`stages.depth.kinect.to_millimetres_u16` in float32 and in place: a quarter
    of its time on a 640x480 frame.

    Raises:
        InputError: A depth beyond 65.535 m, which uint16 millimetres cannot hold.
    """
    mm = depth_m * np.float32(1000.0)
    np.copyto(mm, np.float32(0.0), where=~(mm >= 0.5))  # NaN compares False: it becomes 0 too
    if mm.size and float(mm.max()) >= 65535.5:
        raise InputError(f"depth_m: expected depths up to 65.535 m to store as uint16 mm, got {float(mm.max()) / 1e3:.3f} m")
    mm += np.float32(0.5)  # values are >= 0: truncation after + 0.5 rounds
    return mm.astype(np.uint16)


def scene_for_render(task: Task, episode: dict, objects: list[dict], physics: Any) -> RenderScene:
    """The task's ``render_scene`` where it has one, else its ``final_scene`` (compiled anew)."""
    if task.render_scene is not None:
        return task.render_scene(episode, objects, physics)
    model, data = task.final_scene(episode, objects, physics)
    return RenderScene(model, data, geom_labels(model), functools.partial(pose_at_rest, model, data))


def _cast(scene: RenderScene, pose: CameraPose, params: RenderParams, casts: dict | None, frame: str) -> RayCast:
    """The ray cast of ``scene`` from ``pose``, kept in ``casts`` (when given) under the frame's
    name and the pose: the robustness suite measures one cast through every family's sensor."""
    key = (frame, pose.rotation.tobytes(), np.asarray(pose.position, dtype=np.float64).tobytes())
    if casts is not None and key in casts:
        return casts[key]
    cast = raycast(scene.model, scene.data, pose, params.intrinsics, params.max_depth_m, params.raycast_step_px,
                   scene.labels, params.raycaster)
    if casts is not None:
        casts[key] = cast
    return cast


def before_release_depth(task, scene: RenderScene, episode: dict, objects, view, params: RenderParams,
                         plane: PlaneRemovalParams, measurement: Measurement, rng: np.random.Generator,
                         casts: dict | None = None) -> np.ndarray:
    """Depth (m, NaN = none) of the view just before the release: the settled scene the camera
    saw before the placement, from the measurement's pose for that frame, with the gripper and
    arm where the measurement has them (the task's ``release_point``), its own sensor noise
    (``rng``) and calibration, and the ground plane removed as in the frame after. Leaves
    ``scene`` posed as before the release.
    """
    scene.pose(task.scene_before_release(list(objects)))
    pose = measurement.before_pose(view.pose)
    ideal = _cast(scene, pose, params, casts, "before").depth_m
    if measurement.occluder is not None and task.release_point is not None:
        arm = box_depth(pose, params.intrinsics, occluder_boxes(task.release_point(episode, list(objects)),
                                                                 measurement.occluder, pose.position))
        ideal = np.where(np.isfinite(ideal), np.minimum(ideal, arm), np.where(np.isfinite(arm), arm, ideal))
    measured = measure(ideal, params.intrinsics, measurement, measurement.before_calibration, rng)
    return remove_ground_plane(measured, params.intrinsics, plane).depth_m


@dataclass(frozen=True)
class TaskCamera:
    """What a task's own settings (``tasks.<task>.render``) make of ``render``'s: the ranges its
    camera is drawn from and its plane removal."""

    viewpoint: ViewpointParams
    plane: PlaneRemovalParams

    @classmethod
    def of(cls, render: RenderParams, task: RenderSettings, name: str) -> TaskCamera:
        return cls(task.viewpoint_within(render.viewpoint, name), task.plane_removal_within(render.plane_removal))


def render_frame(task_name: str, episode: dict, objects: tuple, physics: Any, params: RenderParams,
                 camera: TaskCamera, seed: int, measurement: Measurement | None = None,
                 casts: dict | None = None) -> tuple[dict, FrameView]:
    """One episode's frame: its table row (:data:`FRAMES_V2`) and its MCAP view.

    Flags, in the order they are checked: ``camera_inside_object`` (the sampled camera
    centre lies in a geom or below the ground; nothing is cast, the images are zero),
    ``sees_nothing`` (the sensor model returns fewer than ``min_valid_pixels`` depths;
    zero depth), ``container_out_of_view`` (the scene has a container but no container
    pixel is in the clean mask; the images are kept), else ``ok``. A task with a
    ``scene_before_release`` also gets ``before_depth_mm``: the same view just before the
    placement, with its own sensor noise (stream ``<task>.kinect.before``).

    Args:
        task_name: The registered task whose ``final_scene`` rebuilds the episode.
        episode: The episode's row of the episodes table.
        objects: Its rows of the objects table, in object order.
        physics: ``simulate.physics`` (the scene is rebuilt with the same model options).
        params: The ``render`` section.
        camera: The task's viewpoint ranges and plane removal (:class:`TaskCamera`).
        seed: The global seed (``simulate.seed``).
        measurement: The sensor and the differences between the two frames
            (:mod:`stages.imaging.measurement`); None: the Kinect model as ``params`` sets it.
        casts: The episode's ray casts so far, reused and extended (one scene measured
            through several sensors); None: cast anew.
    """
    intr = params.intrinsics
    measurement = measurement or Measurement(params.kinect)
    index = int(episode["episode"])
    task = TASKS.get(task_name)
    scene = scene_for_render(task, episode, list(objects), physics)
    centre = np.array([episode["container_x_m"], episode["container_y_m"],
                       episode["container_floor_z_m"] + episode["container_height_m"] / 2])
    stream = task_name if params.seed == 0 else f"{task_name}.{params.seed}"
    plane = camera.plane
    view = sample_viewpoint(camera.viewpoint, centre, episode["container_yaw_rad"],
                            episode_rng(seed, f"{stream}.camera", index))
    depth = np.full(intr.shape, np.nan, dtype=np.float32)
    mask = np.zeros(intr.shape, dtype=np.uint8)
    fitted, removed = None, 0.0
    if geom_containing(scene.model, scene.data, view.pose.position) is not None:
        flag = FLAG_CAMERA_INSIDE
    else:
        labels = scene.labels
        cast = _cast(scene, view.pose, params, casts, "after")
        mask = cast.mask
        measured = measure(cast.depth_m, intr, measurement, measurement.after_calibration,
                           episode_rng(seed, f"{stream}.kinect", index))
        if np.count_nonzero(np.isfinite(measured)) < params.min_valid_pixels:
            flag = FLAG_SEES_NOTHING
        else:
            result = remove_ground_plane(measured, intr, plane)
            depth, fitted, removed = result.depth_m, result.plane, float(result.plane_mask.mean())
            # A task without container geoms (stacking aims at a workspace box) has none to miss.
            missed = np.any(labels == MASK_CONTAINER) and not np.any(mask == MASK_CONTAINER)
            flag = FLAG_NO_CONTAINER if missed else FLAG_OK
    before_mm = None
    if task.scene_before_release is not None and flag != FLAG_CAMERA_INSIDE:
        before_mm = millimetres(before_release_depth(task, scene, episode, objects, view, params, plane, measurement,
                                                     episode_rng(seed, f"{stream}.kinect.before", index), casts))
    depth_mm = millimetres(depth)
    true_normal = view.pose.rotation[2]  # world up in the camera frame: the third row of R
    error = None if fitted is None else math.degrees(math.acos(min(1.0, abs(float(np.dot(fitted[:3], true_normal))))))
    box = container_box_px(episode, view, intr)
    row = {
        "episode": index, "flag": flag, "n_objects": len(objects),
        "width": intr.width, "height": intr.height, "fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
        "depth_mm": depth_mm.tobytes(), "mask": mask.tobytes(),
        "before_depth_mm": None if before_mm is None else before_mm.tobytes(),
        "world_to_camera": view.pose.world_to_camera().ravel().tolist(),
        "camera_x_m": view.pose.position[0], "camera_y_m": view.pose.position[1], "camera_z_m": view.pose.position[2],
        "distance_m": view.distance_m, "elevation_deg": view.elevation_deg, "azimuth_deg": view.azimuth_deg,
        "target_x_m": view.target[0], "target_y_m": view.target[1], "target_z_m": view.target[2],
        **{f"plane_{k}": (None if fitted is None else fitted[i]) for i, k in enumerate("abcd")},
        "plane_error_deg": error,
        "valid_share": float(np.count_nonzero(depth_mm)) / depth_mm.size, "plane_removed_share": removed,
        "container_u_min_px": box[0], "container_v_min_px": box[1],
        "container_u_max_px": box[2], "container_v_max_px": box[3],
    }
    return row, FrameView(index, flag, depth_mm, mask, view.pose, before_mm)


def episode_measurement(task_name: str, index: int, params: RenderParams, seed: int,
                        shift: tuple[str, Shift] | None = None) -> Measurement:
    """The measurement of episode ``index``: randomised as ``params.randomise`` says (stream
    ``<task>[.<render seed>].measurement``), or one named suite shift (stream ``...shift.<name>``)."""
    stream = task_name if params.seed == 0 else f"{task_name}.{params.seed}"
    if shift is not None:
        name, family = shift
        return draw_measurement(params.kinect, None, family, episode_rng(seed, f"{stream}.shift.{name}", index))
    if not params.randomise.enabled:
        return Measurement(params.kinect)
    return draw_measurement(params.kinect, params.randomise, None, episode_rng(seed, f"{stream}.measurement", index))


def render_shard(shard: FrameShard, task_name: str, params: RenderParams, camera: TaskCamera, physics: Any,
                 seed: int, provenance: Provenance) -> tuple[bytes, bytes, pa.Table]:
    """Render one shard on a dask worker: its Parquet bytes, MCAP bytes and summary columns."""
    worker_setup()  # one OpenCV thread; malloc fit for image-sized arrays
    rows, views = [], []
    for episode, objects in zip(shard.episode_rows, shard.object_rows):
        measurement = episode_measurement(task_name, int(episode["episode"]), params, seed)
        row, view = render_frame(task_name, episode, objects, physics, params, camera, seed, measurement)
        rows.append(row)
        views.append(view)
    table = pa.Table.from_pylist(rows, schema=FRAMES_V2.arrow())
    mcap = frames_shard(views, params.intrinsics, provenance, params.point_cloud_stride_px)
    return parquet_bytes(table, FRAMES_V2, provenance), mcap, table.select(SUMMARY_COLUMNS)


def _shards(episodes: pa.Table, objects: pa.Table, size: int) -> list[FrameShard]:
    """Shards of the ``ok`` episodes, each carrying its rows (objects in object order)."""
    ok = episodes.filter(pc.equal(episodes.column("status"), "ok")).sort_by("episode").to_pylist()
    per_episode: dict[int, list[dict]] = {}
    for row in objects.sort_by([("episode", "ascending"), ("object", "ascending")]).to_pylist():
        per_episode.setdefault(row["episode"], []).append(row)
    return [
        FrameShard(s.index, s.start, s.stop, tuple(ok[s.start:s.stop]),
                   tuple(tuple(per_episode.get(r["episode"], ())) for r in ok[s.start:s.stop]))
        for s in make_shards(len(ok), size)
    ]


def episode_tables(paths, task: Task, with_files: bool = False):
    """The episode and object tables of a task: the nominal episodes, then stage ``enrich``'s
    extra ones where ``enriched/`` holds any. With ``with_files``: each with the files read."""
    found = []
    for name, schema in (("episodes.parquet", task.episode_schema), ("objects.parquet", task.object_schema)):
        files = paths.episode_files(name)
        table = pa.concat_tables([read_parquet(f, schema) for f in files])
        found.append((table, files) if with_files else table)
    return tuple(found)


def run(ctx: StageContext) -> dict[str, Any]:
    """Render every 'ok' episode of ``ctx.task``; returns the readable summary."""
    return render_into(ctx, ctx.params.render, ctx.paths.depth_dir)


def episode_shards(ctx: StageContext, params: RenderParams, keep_episodes=None,
                   stage: str = STAGE) -> tuple[list[FrameShard], Provenance, int]:
    """The frame shards of ``ctx.task``'s 'ok' episodes (only ``keep_episodes`` when given), the
    provenance of what is rendered from them and the number of episodes read."""
    task = TASKS.get(ctx.task)
    paths = ctx.paths
    (episodes, episode_files), (objects, object_files) = episode_tables(paths, task, with_files=True)
    if keep_episodes is not None:
        kept = pa.array(sorted(keep_episodes), pa.int64())
        episodes = episodes.filter(pc.is_in(episodes.column("episode"), kept))
        objects = objects.filter(pc.is_in(objects.column("episode"), kept))
    provenance = Provenance(
        schema="", schema_version=0, stage=stage,
        params_hash=params_hash(params, ctx.task_params.render, {"seed": ctx.params.simulate.seed}),
        inputs={str(p.relative_to(ctx.root)): file_digest(p) for p in (*episode_files, *object_files)},
    )
    return _shards(episodes, objects, params.shard_episodes), provenance, len(episodes)


def render_into(ctx: StageContext, params: RenderParams, out_dir, keep_episodes=None) -> dict[str, Any]:
    """Render the 'ok' episodes of ``ctx.task`` (only ``keep_episodes`` when given) into ``out_dir``."""
    shards, provenance, n_episodes = episode_shards(ctx, params, keep_episodes)
    own = ctx.task_params.render
    work = functools.partial(render_shard, task_name=ctx.task, params=params, camera=TaskCamera.of(params, own, ctx.task),
                             physics=ctx.params.simulate.physics, seed=ctx.params.simulate.seed, provenance=provenance)
    store = ShardStore.of(ctx.root, ctx.stage)
    summaries: dict[int, pa.Table] = {}
    rendered = [row["episode"] for shard in shards for row in shard.episode_rows]
    with staged_dir(out_dir, episodes=rendered) as out:
        for shard, (frames, mcap, summary) in run_with_store(
            work, shards, frame_keys(ctx, params, shards, __name__), store, pack_frames,
            functools.partial(unpack_frames, provenance=provenance), ctx.runner, f"render {ctx.task}", ctx.console,
        ):
            write_bytes_atomic(out / f"frames-{shard.index:05d}.parquet", frames)
            write_bytes_atomic(out / f"frames-{shard.index:05d}.mcap", mcap)
            summaries[shard.index] = summary
    return {**summarise(summaries, n_episodes, len(shards), out_dir), **store.summary()}


def summarise(tables: dict[int, pa.Table], n_episodes: int, n_shards: int, out_dir) -> dict[str, Any]:
    """The readable summary of a render run."""
    summary = pa.concat_tables([tables[i] for i in sorted(tables)]) if tables else None
    flags = Counter(summary.column("flag").to_pylist()) if summary is not None else Counter()
    ok = summary.filter(pc.equal(summary.column("flag"), FLAG_OK)) if summary is not None else None
    frames = sum(flags.values())

    def mean(column: str) -> float:
        values = ok.column(column).drop_null() if ok is not None else pa.array([], pa.float64())
        return round(float(pc.mean(values).as_py()), 4) if len(values) else 0.0

    off = ok.filter(pc.greater(ok.column("plane_error_deg"), 2.0)).num_rows if ok is not None else 0
    return {
        "frames": frames,
        "episodes not rendered (status not ok)": n_episodes - frames,
        **{f"flagged {flag}": flags.get(flag, 0) for flag in FLAGS if flag != FLAG_OK},
        "valid-pixel share (ok frames)": mean("valid_share"),
        "plane-removed share (ok frames)": mean("plane_removed_share"),
        "plane fits > 2 deg off the ground": off,
        "shards": n_shards,
        "written to": str(out_dir),
    }

