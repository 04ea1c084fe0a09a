"""Stage ``preprocess``: network inputs and targets from the depth frames (SPEC A5, A6).

Reads ``datasets/<task>/depth/frames-*.parquet``, ``datasets/<task>/features.parquet`` and,
when it exists, ``datasets/<task>/modes/modes.parquet``. For every frame flagged ``ok``:
heights in the tabletop frame -> B-bit bitmap, crop around the container, resize
(:mod:`stages.depth.bitmap`), then the input channels normalised about half the bit depth
(:mod:`stages.depth.sobel`: Sobel Gx, Gy, magnitude by default; ``tasks.<task>.preprocess.channels``
may add the raw bitmap ``depth`` and, for a task that renders the scene before the
release, the height ``change`` since then). Targets: the mode map (each object's pixels take its
placement's class, container and background are classes of their own) and the image's
class where exactly one object is judged.

Class layout (``classes.parquet``): 0 background (nothing, ground, removed plane),
1 container, then the modes from 2: ``success`` first, the failure modes in key order,
``noise`` (DBSCAN outliers) last; 255 marks pixels to ignore (an object without a
judged placement). Without ``modes/modes.parquet`` (the modes stage has not run) the
targets fall back to the instructor's rule, classes ``success`` and ``failure`` from
``features.parquet``; the summary says which source was used.

Writes ``datasets/<task>/preprocessed/``: ``shard-NNNNN.parquet`` per depth shard
(:data:`schemas.depth.PREPROCESSED_V1`) and ``classes.parquet`` (:data:`schemas.depth.CLASSES_V1`).

Recipe: ``outcome run preprocess --task cuboid_placement``.
"""

from __future__ import annotations

import functools
import hashlib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.arrays import row_views
from pipeline.artefacts import check_schema, read_provenance, write_parquet
from pipeline.atomic import staged_dir, write_bytes_atomic
from pipeline.errors import ConfigError, InputError, SchemaError
from pipeline.manifest import check_listed_file, folder_manifest
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import Shard, episode_rng
from pipeline.shard_store import ShardStore, run_with_store
from pipeline.stage import StageContext
from schemas.depth import (
    CLASS_BACKGROUND,
    CLASS_CONTAINER,
    CLASS_FIRST_MODE,
    CLASS_IGNORE,
    CLASSES_V1,
    FLAG_OK,
    FRAMES_V2,
    MASK_CONTAINER,
    MASK_FIRST_OBJECT,
    MASK_GROUND,
    PREPROCESSED_V1,
)
from stages.depth.bitmap import BitmapParams, crop_around, cut, intensity_from_mm, plane_reference, resize
from stages.depth.camera import Intrinsics
from stages.depth.container_frame import (
    BOX_COLUMNS,
    CONTAINER_DISTANCE,
    ContainerBox,
    bitmap_channels,
    container_distance,
    outer_box_px,
    with_container_distance,
)
from stages.depth.planes import MIN_PLANE_PIXELS, PlaneRemovalParams, fit_plane_strided
from stages.depth.registration import align_before
from stages.depth.shifts import ContainerPoseShift, IntrinsicsShift, believed_box, believed_intrinsics
from stages.depth.sobel import NEEDS_BEFORE, SOBEL_INPUT, network_channels
from stages.imaging.depth_mcap import parquet_bytes, worker_setup
from stages.imaging.params import BeliefRandomiseParams, PreprocessParams
from stages.imaging.reuse import depth_keys, pack_inputs, unpack_inputs
from stages.imaging.targets import placement_modes
from stages.tasks import TASKS

STAGE = "preprocess"


@dataclass(frozen=True, eq=False)
class DepthShard(Shard):
    """One frames file, with the class index of every object of its episodes (255: not judged).

    The file's bytes travel with the shard (read on the client), so workers need no
    shared file system.
    """

    name: str = ""
    data: bytes = b""
    classes: tuple = ()  # ((episode, (class of object 0, ...)), ...)
    boxes: tuple = ()  # ((episode, (ContainerBox, wall m)), ...) when a channel or a belief needs the container's box

    def describe(self) -> str:
        return f"shard {self.index} ({self.name})"


@dataclass(frozen=True)
class Preprocessing:
    """How a task's frames become network inputs: everything a worker needs besides the frames.

    Attributes:
        bitmap: The bitmap and crop of the task.
        channels: The input channels to compute (:data:`stages.depth.sobel.INPUT_CHANNELS`).
        heights: ``plane`` (above each frame's own fitted ground plane) or ``pose`` (from the
            camera's known pose).
        plane_fit, plane_fit_stride_px: The ground-plane fit, where a frame has no fitted plane of
            its own, and the pixel grid it is fitted on.
        register_before: ``ecc`` (the frame before aligned to the frame after) or ``none``.
        beliefs: What the preprocessing believes off the truth: the training randomisation's
            bounds, one robustness-suite shift, or None (the truth).
        stream, seed: The generator of those beliefs: ``episode_rng(seed, stream, episode)``.
    """

    bitmap: BitmapParams
    channels: tuple[str, ...] = SOBEL_INPUT
    heights: str = "pose"
    plane_fit: PlaneRemovalParams = PlaneRemovalParams()
    plane_fit_stride_px: int = 1
    register_before: str = "none"
    beliefs: BeliefRandomiseParams | ContainerPoseShift | IntrinsicsShift | None = None
    stream: str = ""
    seed: int = 0

    def believed(self, episode: int, box: ContainerBox, intrinsics: Intrinsics) -> tuple[ContainerBox, Intrinsics]:
        """The container box and intrinsics the preprocessing uses for ``episode`` (draws: the
        box's x, y, yaw, then fx, fy, cx, cy)."""
        beliefs = self.beliefs
        if beliefs is None or (isinstance(beliefs, BeliefRandomiseParams) and not beliefs.enabled):
            return box, intrinsics
        rng = episode_rng(self.seed, self.stream, episode)
        if isinstance(beliefs, BeliefRandomiseParams):
            box = believed_box(box, beliefs.container_position_m, beliefs.container_yaw_deg, rng)
            return box, believed_intrinsics(intrinsics, beliefs.focal_share, beliefs.principal_px, rng)
        if isinstance(beliefs, ContainerPoseShift):
            return believed_box(box, beliefs.position_m, beliefs.yaw_deg, rng), intrinsics
        return box, believed_intrinsics(intrinsics, beliefs.focal_share, beliefs.principal_px, rng)


def _metres(depth_mm: np.ndarray) -> np.ndarray:
    depth = depth_mm.astype(np.float32) * np.float32(1e-3)
    depth[depth_mm == 0] = np.nan
    return depth


def preprocess_frame(frame: dict, depth_mm: np.ndarray, mask: np.ndarray, lut: np.ndarray, prep: Preprocessing,
                     before_mm: np.ndarray | None = None, box: ContainerBox | None = None, wall_m: float = 0.0) -> dict:
    """Inputs and targets of one ``ok`` frame.

    Args:
        frame: The frame's scalar columns of :data:`FRAMES_V2` (intrinsics, pose, box).
        depth_mm: Its (height, width) uint16 depth in millimetres, 0 = none.
        mask: Its (height, width) uint8 instance mask.
        lut: (256,) uint8 instance id -> class index of this episode.
        prep: How the task's frames become inputs (:class:`Preprocessing`).
        before_mm: The frame's depth just before the release (same layout as ``depth_mm``),
            for the ``change`` channel.
        box, wall_m: The container's inner box and its wall thickness, for the
            ``container_distance`` channel and for a crop from believed values.

    Returns:
        The columns of :data:`PREPROCESSED_V1` except the image-level target.
    """
    bitmap, channels = prep.bitmap, prep.channels
    world_to_camera = np.asarray(frame["world_to_camera"], dtype=np.float64).reshape(4, 4)
    camera_to_world = np.eye(4)  # the rigid inverse: [R^T, -R^T t]
    camera_to_world[:3, :3] = world_to_camera[:3, :3].T
    camera_to_world[:3, 3] = -world_to_camera[:3, :3].T @ world_to_camera[:3, 3]
    intrinsics = Intrinsics(width=frame["width"], height=frame["height"], fx=frame["fx"], fy=frame["fy"],
                            cx=frame["cx"], cy=frame["cy"])
    box_px = (frame["container_u_min_px"], frame["container_v_min_px"], frame["container_u_max_px"],
              frame["container_v_max_px"])
    if box is not None and prep.beliefs is not None:
        seen, believed = prep.believed(frame["episode"], box, intrinsics)
        if (seen, believed) != (box, intrinsics):
            box, intrinsics = seen, believed
            box_px = outer_box_px(box, wall_m, camera_to_world[:3, :3], camera_to_world[:3, 3], intrinsics)
    crop = crop_around(box_px, bitmap)
    fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy

    def reference(depth: np.ndarray, stored: bool, fallback: np.ndarray | None = None) -> np.ndarray:
        """The tabletop the heights are measured from (``fallback``: where the frame has too
        few depths of its own for a plane fit, as a frame before mostly hidden by the arm)."""
        if prep.heights == "pose":
            return camera_to_world
        if stored and frame.get("plane_a") is not None:
            return plane_reference(tuple(frame[f"plane_{k}"] for k in "abcd"))
        metres = _metres(depth)
        if fallback is not None and np.count_nonzero(np.isfinite(metres)) < MIN_PLANE_PIXELS:
            return fallback
        return plane_reference(fit_plane_strided(metres, intrinsics, prep.plane_fit, prep.plane_fit_stride_px))

    def bitmap_of(depth: np.ndarray, tabletop: np.ndarray) -> np.ndarray:
        image = intensity_from_mm(cut(depth, crop), tabletop, fx, fy, cx, cy, (crop.u, crop.v), bitmap)
        return resize(image, bitmap)

    tabletop = reference(depth_mm, stored=True)
    after = bitmap_of(depth_mm, tabletop)
    before = None
    if NEEDS_BEFORE in channels and before_mm is not None:
        before = bitmap_of(before_mm, reference(before_mm, stored=False, fallback=tabletop))
        if prep.register_before == "ecc":
            before = align_before(after, before)
    inputs = network_channels(after, bitmap.bit_depth, bitmap_channels(channels), before)
    if CONTAINER_DISTANCE in channels:
        if box is None:
            raise InputError(f"channel {CONTAINER_DISTANCE!r} of episode {frame['episode']}: no container box given")
        distance = container_distance(cut(depth_mm, crop), camera_to_world, fx, fy, cx, cy, (crop.u, crop.v), box)
        inputs = with_container_distance(inputs, channels, resize(distance, bitmap))
    mode_map = resize(cv2.LUT(cut(mask, crop), lut), bitmap, labels=True)
    return {
        "episode": frame["episode"], "input": inputs.astype("<f4", copy=False).tobytes(), "input_shape": list(inputs.shape), "input_dtype": "<f4",
        "channels": ",".join(channels),
        "mode_map": mode_map.tobytes(), "mode_map_shape": list(mode_map.shape),
        "n_objects": frame["n_objects"], "crop_u_px": crop.u, "crop_v_px": crop.v,
        "crop_width_px": crop.width, "crop_height_px": crop.height,
        "valid_share": float(np.count_nonzero(cut(depth_mm, crop))) / (crop.width * crop.height),
    }


def container_boxes(episodes_table: Path) -> dict[int, tuple[ContainerBox, float]]:
    """Episode -> its container's inner box and wall thickness (m), from the simulation's episodes table."""
    if not episodes_table.exists():
        raise SchemaError(f"{episodes_table}: not found; the container's box (channel {CONTAINER_DISTANCE!r}, a "
                          "believed crop) is read from it")
    columns = ["episode", *BOX_COLUMNS, "wall_thickness_m"]
    check_listed_file(episodes_table, hashed=True)
    names = pq.read_schema(episodes_table).names
    missing = [c for c in columns if c not in names]
    if missing:
        raise SchemaError(f"{episodes_table}: the container's box needs the columns {missing}")
    return {r["episode"]: (ContainerBox.from_row(r), r["wall_thickness_m"])
            for r in pq.read_table(episodes_table, columns=columns).to_pylist()}


def _lut(object_classes: tuple[int, ...]) -> np.ndarray:
    """Instance id -> class index for one episode (uint8, 256 entries)."""
    lut = np.full(256, CLASS_IGNORE, dtype=np.uint8)
    lut[:MASK_FIRST_OBJECT] = CLASS_BACKGROUND
    lut[MASK_CONTAINER] = CLASS_CONTAINER
    lut[MASK_GROUND] = CLASS_BACKGROUND
    lut[MASK_FIRST_OBJECT:MASK_FIRST_OBJECT + len(object_classes)] = object_classes
    return lut


def preprocess_shard(shard: DepthShard, prep: Preprocessing, class_names: tuple[str, ...],
                     provenance: Provenance) -> tuple[bytes, dict[str, Any]]:
    """Preprocess one frames file on a worker: its Parquet bytes and its counts."""
    worker_setup()  # one OpenCV thread; malloc fit for image-sized arrays
    table = pq.read_table(pa.BufferReader(shard.data), page_checksum_verification=True)
    frames = table.drop_columns(["depth_mm", "mask", "before_depth_mm"]).to_pylist()
    flags = Counter(f["flag"] for f in frames)
    shape = (frames[0]["height"], frames[0]["width"]) if frames else (0, 0)
    # Views of every frame, flagged ones included: skipping them costs nothing, while
    # filtering the table first would copy every image.
    depths = row_views(table.column("depth_mm"), "<u2", shape)
    masks = row_views(table.column("mask"), "u1", shape)
    befores = row_views(table.column("before_depth_mm"), "<u2", shape, nullable=True)
    classes, boxes = dict(shard.classes), dict(shard.boxes)
    rows = []
    for frame, depth_mm, mask, before_mm in zip(frames, depths, masks, befores):
        if frame["flag"] != FLAG_OK:
            continue
        object_classes = classes.get(frame["episode"], ())
        box, wall = boxes.get(frame["episode"], (None, 0.0))
        record = preprocess_frame(frame, depth_mm, mask, _lut(object_classes), prep, before_mm, box, wall)
        # The image has a class when exactly one of its objects is judged: the cuboid in
        # cuboid_placement_single, the released object among unjudged clutter or a stack.
        judged = [c for c in object_classes if c != CLASS_IGNORE]
        record["image_class"] = int(judged[0]) if len(judged) == 1 else None
        record["image_mode"] = class_names[judged[0]] if len(judged) == 1 else None
        rows.append(record)
    out = pa.Table.from_pylist(rows, schema=PREPROCESSED_V1.arrow())
    counts = {"flags": flags, "images": out.num_rows, "labelled": out.num_rows - out.column("image_class").null_count,
              "valid_share": out.column("valid_share").to_pylist()}
    return parquet_bytes(out, PREPROCESSED_V1, provenance), counts


def _depth_shards(files: list[Path], modes: dict, class_index: dict[str, int],
                  boxes: dict[int, tuple[ContainerBox, float]] | None = None) -> list[DepthShard]:
    """One shard per frames file, with the class of every object of its episodes (and their container boxes)."""
    shards, start = [], 0
    for i, path in enumerate(files):
        check_schema(path, read_provenance(path), FRAMES_V2)
        ids = pq.read_table(path, columns=["episode", "n_objects"]).to_pylist()
        classes = tuple((r["episode"], tuple(class_index[modes[(r["episode"], o)]] if (r["episode"], o) in modes
                                             else CLASS_IGNORE for o in range(r["n_objects"]))) for r in ids)
        shard_boxes = tuple((r["episode"], boxes[r["episode"]]) for r in ids) if boxes is not None else ()
        shards.append(DepthShard(i, start, start + len(ids), path.name, path.read_bytes(), classes, shard_boxes))
        start += len(ids)
    return shards


def run(ctx: StageContext) -> dict[str, Any]:
    """Preprocess every depth shard of ``ctx.task``; returns the readable summary."""
    return preprocess_from(ctx, ctx.paths.depth_dir, ctx.paths.preprocessed_dir)


def preparation(ctx: StageContext, beliefs: Any = "randomise", stream: str | None = None) -> Preprocessing:
    """How ``ctx.task``'s frames become inputs: the task's channels, bitmap, height reference and
    registration, and the beliefs ``preprocess.randomise`` draws (or ``beliefs``: one suite
    shift, or None, on the generator ``stream``)."""
    params: PreprocessParams = ctx.params.preprocess
    own = ctx.task_params.preprocess
    if beliefs == "randomise":
        beliefs, stream = params.randomise, f"{ctx.task}.beliefs"
    return Preprocessing(own.bitmap_within(params.bitmap, ctx.task), own.channels_or(params.channels), params.heights,
                         params.plane_fit, params.plane_fit_stride_px, params.register_before, beliefs, stream or "",
                         ctx.params.simulate.seed)


def preprocess_from(ctx: StageContext, depth_dir: Path, out_dir: Path, prep: Preprocessing | None = None,
                    stage: str = STAGE, hash_extra: dict | None = None) -> dict[str, Any]:
    """Preprocess the depth shards in ``depth_dir`` of ``ctx.task`` into ``out_dir`` (``prep``: as
    :func:`preparation` makes it by default; ``stage`` and ``hash_extra``: the provenance's stage
    and what else its params hash covers)."""
    task = TASKS.get(ctx.task)
    params: PreprocessParams = ctx.params.preprocess
    own = ctx.task_params.preprocess
    paths = ctx.paths
    prep = prep or preparation(ctx)
    channels = prep.channels
    if NEEDS_BEFORE in channels and task.scene_before_release is None:
        raise ConfigError(f"tasks.{ctx.task}.preprocess.channels: {NEEDS_BEFORE!r} needs a frame from before the release, "
                          f"and {ctx.task} renders none (tasks with one: the YCB tasks)")
    if not depth_dir.is_dir():
        raise SchemaError(f"{depth_dir}: depth frames not found; run 'outcome run render --task {ctx.task}' first")
    manifest = folder_manifest(depth_dir)
    files = manifest.files("frames-*.parquet")  # none when no episode ended 'ok'
    modes, names, source, inputs = placement_modes(paths, task)
    class_names = ("background", "container", *names)
    class_index = {name: CLASS_FIRST_MODE + i for i, name in enumerate(names)}
    boxes = None
    believes = prep.beliefs is not None and not (isinstance(prep.beliefs, BeliefRandomiseParams) and not prep.beliefs.enabled)
    if CONTAINER_DISTANCE in channels or believes:
        boxes = {}
        for table in paths.episode_files("episodes.parquet"):  # the nominal episodes, then enrich's extra ones
            boxes.update(container_boxes(table))
            inputs[table] = file_digest(table)
    shards = _depth_shards(files, modes, class_index, boxes)
    # sha256 of the bytes already read: what file_digest would compute, without a second read.
    inputs.update({depth_dir / s.name: hashlib.sha256(s.data).hexdigest() for s in shards})
    for shard in shards:
        manifest.check_digest(depth_dir / shard.name, inputs[depth_dir / shard.name])
    hashed = (params, own) if hash_extra is None else (params, own, hash_extra)
    provenance = Provenance(schema="", schema_version=0, stage=stage, params_hash=params_hash(*hashed),
                            inputs={str(p.relative_to(ctx.root)): d for p, d in inputs.items()})
    bitmap = prep.bitmap
    work = functools.partial(preprocess_shard, prep=prep, class_names=class_names, provenance=provenance)
    flags: Counter = Counter()
    images = labelled = 0
    valid: list[float] = []
    store = ShardStore.of(ctx.root, ctx.stage)
    keys = depth_keys(ctx, shards, __name__, prep=prep, class_names=class_names, params=hashed)
    with staged_dir(out_dir) as out:
        label = f"{stage} {ctx.task}" + (f" {out_dir.name}" if stage != STAGE else "")
        for shard, (data, counts) in run_with_store(work, shards, keys, store, pack_inputs, functools.partial(
                unpack_inputs, provenance=provenance), ctx.runner, label, ctx.console):
            write_bytes_atomic(out / f"shard-{shard.index:05d}.parquet", data)
            flags.update(counts["flags"])
            images += counts["images"]
            labelled += counts["labelled"]
            valid.extend(counts["valid_share"])
        per_mode = Counter(modes.values())
        classes = pa.table({
            "class_index": list(range(len(class_names))), "name": list(class_names),
            "kind": ["background", "container"] + ["mode"] * len(names),
            "placements": [0, 0] + [per_mode[n] for n in names],
        })
        write_parquet(out / "classes.parquet", classes, CLASSES_V1, provenance)
    return {
        "images": images,
        **{f"skipped {flag}": n for flag, n in sorted(flags.items()) if flag != FLAG_OK},
        "images with an image-level target": labelled,
        "classes": len(class_names),
        "targets from": source,
        "valid-pixel share in the crops": round(float(np.mean(valid)), 4) if valid else 0.0,
        "input": f"{len(channels)} x {bitmap.output_px[0]} x {bitmap.output_px[1]} float32 "
                 f"({','.join(channels)})",
        **store.summary(),
        "written to": str(out_dir),
    }

