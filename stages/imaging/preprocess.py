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
from pipeline.artefacts import check_schema, read_parquet, read_provenance, write_parquet
from pipeline.atomic import staged_dir, write_bytes_atomic
from pipeline.errors import ConfigError, InputError, SchemaError
from pipeline.params import params_hash
from pipeline.provenance import Provenance, file_digest
from pipeline.runner import Shard, run_shards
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
from schemas.modes import MODES_V1
from stages.depth.bitmap import BitmapParams, crop_around, cut, intensity_from_mm, resize
from stages.depth.container_frame import (
    BOX_COLUMNS,
    CONTAINER_DISTANCE,
    ContainerBox,
    bitmap_channels,
    container_distance,
    with_container_distance,
)
from stages.depth.sobel import NEEDS_BEFORE, SOBEL_INPUT, network_channels
from stages.imaging.depth_mcap import parquet_bytes, worker_setup
from stages.imaging.params import PreprocessParams
from stages.tasks import TASKS

STAGE = "preprocess"
FALLBACK_CLASSES = ("success", "failure")


@dataclass(frozen=True, eq=False)
class DepthShard(Shard):
    """One frames file, with the class index of every object of its episodes (255: not judged).

    The file's bytes travel with the shard (read on the client), so workers need no
    shared file system.
    """

    name: str = ""
    data: bytes = b""
    classes: tuple = ()  # ((episode, (class of object 0, ...)), ...)
    boxes: tuple = ()  # ((episode, ContainerBox), ...) when a channel needs the container's box

    def describe(self) -> str:
        return f"shard {self.index} ({self.name})"


def mode_names(modes: list[str]) -> list[str]:
    """Class names of the modes: ``success`` first, failure keys sorted, ``noise`` last."""
    unique = set(modes)
    failures = sorted(unique - {"success", "noise"})
    return [m for m in ("success",) if m in unique] + failures + [m for m in ("noise",) if m in unique]


def placement_modes(paths, task) -> tuple[dict[tuple[int, int], str], list[str], str, dict[str, str]]:
    """Mode of every judged placement, the mode class names, the source and input hashes."""
    features = read_parquet(paths.features, task.features_schema).select(["episode", "object", "success"])
    inputs = {paths.features: file_digest(paths.features)}
    modes_table = paths.modes_dir / "modes.parquet"
    if modes_table.exists():
        table = read_parquet(modes_table, MODES_V1).select(["episode", "object", "mode"]).to_pylist()
        inputs[modes_table] = file_digest(modes_table)
        judged = {(r["episode"], r["object"]) for r in features.to_pylist()}
        modes = {(r["episode"], r["object"]): r["mode"] for r in table if (r["episode"], r["object"]) in judged}
        return modes, mode_names(list(modes.values())), "modes/modes.parquet", inputs
    modes = {(r["episode"], r["object"]): FALLBACK_CLASSES[0] if r["success"] else FALLBACK_CLASSES[1]
             for r in features.to_pylist()}
    return modes, list(FALLBACK_CLASSES), "features.parquet success (no modes/modes.parquet yet)", inputs


def preprocess_frame(frame: dict, depth_mm: np.ndarray, mask: np.ndarray, lut: np.ndarray,
                     bitmap: BitmapParams, channels: tuple[str, ...] = SOBEL_INPUT,
                     before_mm: np.ndarray | None = None, box: ContainerBox | None = None) -> dict:
    """Inputs and targets of one ``ok`` frame.

    Args:
        frame: The frame's scalar columns of :data:`FRAMES_V2` (intrinsics, pose, box).
        depth_mm: Its (height, width) uint16 depth in millimetres, 0 = none.
        mask: Its (height, width) uint8 instance mask.
        lut: (256,) uint8 instance id -> class index of this episode.
        bitmap: The bitmap and crop parameters of the frame's task.
        channels: The input channels to compute (:data:`stages.depth.sobel.INPUT_CHANNELS`).
        before_mm: The frame's depth just before the release (same layout as ``depth_mm``),
            for the ``change`` channel.
        box: The container's inner box, for the ``container_distance`` channel.

    Returns:
        The columns of :data:`PREPROCESSED_V1` except the image-level target.
    """
    crop = crop_around((frame["container_u_min_px"], frame["container_v_min_px"],
                        frame["container_u_max_px"], frame["container_v_max_px"]), bitmap)
    world_to_camera = np.asarray(frame["world_to_camera"], dtype=np.float64).reshape(4, 4)
    camera_to_world = np.eye(4)  # the rigid inverse: [R^T, -R^T t]
    camera_to_world[:3, :3] = world_to_camera[:3, :3].T
    camera_to_world[:3, 3] = -world_to_camera[:3, :3].T @ world_to_camera[:3, 3]
    def bitmap_of(depth: np.ndarray) -> np.ndarray:
        image = intensity_from_mm(cut(depth, crop), camera_to_world, frame["fx"], frame["fy"], frame["cx"], frame["cy"],
                                  (crop.u, crop.v), bitmap)
        return resize(image, bitmap)

    before = bitmap_of(before_mm) if NEEDS_BEFORE in channels and before_mm is not None else None
    inputs = network_channels(bitmap_of(depth_mm), bitmap.bit_depth, bitmap_channels(channels), before)
    if CONTAINER_DISTANCE in channels:
        if box is None:
            raise InputError(f"channel {CONTAINER_DISTANCE!r} of episode {frame['episode']}: no container box given")
        distance = container_distance(cut(depth_mm, crop), camera_to_world, frame["fx"], frame["fy"], frame["cx"],
                                      frame["cy"], (crop.u, crop.v), box)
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


def container_boxes(episodes_table: Path) -> dict[int, ContainerBox]:
    """Episode -> its container's inner box, from the simulation's episodes table."""
    if not episodes_table.exists():
        raise SchemaError(f"{episodes_table}: not found; channel {CONTAINER_DISTANCE!r} reads the container's box from it")
    columns = ["episode", *BOX_COLUMNS]
    names = pq.read_schema(episodes_table).names
    missing = [c for c in columns if c not in names]
    if missing:
        raise SchemaError(f"{episodes_table}: channel {CONTAINER_DISTANCE!r} needs the columns {missing}")
    return {r["episode"]: ContainerBox.from_row(r) for r in pq.read_table(episodes_table, columns=columns).to_pylist()}


def _lut(object_classes: tuple[int, ...]) -> np.ndarray:
    """Instance id -> class index for one episode (uint8, 256 entries)."""
    lut = np.full(256, CLASS_IGNORE, dtype=np.uint8)
    lut[:MASK_FIRST_OBJECT] = CLASS_BACKGROUND
    lut[MASK_CONTAINER] = CLASS_CONTAINER
    lut[MASK_GROUND] = CLASS_BACKGROUND
    lut[MASK_FIRST_OBJECT:MASK_FIRST_OBJECT + len(object_classes)] = object_classes
    return lut


def preprocess_shard(shard: DepthShard, bitmap: BitmapParams, channels: tuple[str, ...],
                     class_names: tuple[str, ...], provenance: Provenance) -> tuple[bytes, dict[str, Any]]:
    """Preprocess one frames file on a worker: its Parquet bytes and its counts."""
    worker_setup()  # one OpenCV thread; malloc fit for image-sized arrays
    table = pq.read_table(pa.BufferReader(shard.data))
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
        record = preprocess_frame(frame, depth_mm, mask, _lut(object_classes), bitmap, channels, before_mm,
                                  boxes.get(frame["episode"]))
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
                  boxes: dict[int, ContainerBox] | None = None) -> list[DepthShard]:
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


def preprocess_from(ctx: StageContext, depth_dir: Path, out_dir: Path) -> dict[str, Any]:
    """Preprocess the depth shards in ``depth_dir`` of ``ctx.task`` into ``out_dir``."""
    task = TASKS.get(ctx.task)
    params: PreprocessParams = ctx.params.preprocess
    own = ctx.task_params.preprocess
    paths = ctx.paths
    channels = own.channels_or(params.channels)
    if NEEDS_BEFORE in channels and task.scene_before_release is None:
        raise ConfigError(f"tasks.{ctx.task}.preprocess.channels: {NEEDS_BEFORE!r} needs a frame from before the release, "
                          f"and {ctx.task} renders none (tasks with one: the YCB tasks)")
    if not depth_dir.is_dir():
        raise SchemaError(f"{depth_dir}: depth frames not found; run 'outcome run render --task {ctx.task}' first")
    files = sorted(depth_dir.glob("frames-*.parquet"))  # none when no episode ended 'ok'
    modes, names, source, inputs = placement_modes(paths, task)
    class_names = ("background", "container", *names)
    class_index = {name: CLASS_FIRST_MODE + i for i, name in enumerate(names)}
    boxes = None
    if CONTAINER_DISTANCE in channels:
        boxes = container_boxes(paths.episodes_table)
        inputs[paths.episodes_table] = file_digest(paths.episodes_table)
    shards = _depth_shards(files, modes, class_index, boxes)
    # sha256 of the bytes already read: what file_digest would compute, without a second read.
    inputs.update({depth_dir / s.name: hashlib.sha256(s.data).hexdigest() for s in shards})
    provenance = Provenance(schema="", schema_version=0, stage=STAGE, params_hash=params_hash(params, own),
                            inputs={str(p.relative_to(ctx.root)): d for p, d in inputs.items()})
    bitmap = own.bitmap_within(params.bitmap, ctx.task)
    work = functools.partial(preprocess_shard, bitmap=bitmap, channels=channels, class_names=class_names,
                             provenance=provenance)
    flags: Counter = Counter()
    images = labelled = 0
    valid: list[float] = []
    with staged_dir(out_dir) as out:
        for shard, (data, counts) in run_shards(work, shards, ctx.runner, f"preprocess {ctx.task}", ctx.console):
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
        "written to": str(out_dir),
    }

