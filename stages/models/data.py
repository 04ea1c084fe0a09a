"""``PreprocessedDataset``: a ``torch.utils.data.Dataset`` over ``datasets/<task>/preprocessed/``.

Any ML engineer can use it without the rest of the pipeline::

    from stages.models.data import PreprocessedDataset
    data = PreprocessedDataset("datasets/cuboid_placement_single/preprocessed", target="image")
    x, y = data[0]          # x: float32 (channels, H, W) in [-1, 1]; y: class index (int64)
    data.classes            # class names; the image classes are the modes

``target="image"`` gives the judged object's mode (frames with exactly one judged object),
``target="pixels"`` the per-pixel class map (int64 H x W, 255 = ignore) for segmentation,
over every frame. ``channels=("gx", "gy", "depth")`` keeps those input channels only, in
that order (the folder must hold them: ``tasks.<task>.preprocess.channels``). DBSCAN's outliers (``noise``) are no mode: images of a noise placement
are left out, and noise pixels are ignored.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import torch
from torch.utils.data import Dataset

from pipeline.arrays import chunk_views
from pipeline.artefacts import read_parquet
from pipeline.errors import SchemaError
from pipeline.manifest import folder_manifest
from schemas.depth import CLASS_FIRST_MODE, CLASS_IGNORE, CLASSES_V1, PREPROCESSED_V1
from schemas.modes import NOISE

CLASSES_FILE = "classes.parquet"


def read_preprocessed(folder: Path) -> tuple[pa.Table, pa.Table]:
    """(frames table of every shard in order, classes table) of a preprocessed folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise SchemaError(f"{folder}: no preprocessed shards; run the preprocess stage first")
    shards = folder_manifest(folder).files("shard-*.parquet")
    if not shards:
        raise SchemaError(f"{folder}: no preprocessed shards; run the preprocess stage first")
    frames = pa.concat_tables([read_parquet(p, PREPROCESSED_V1) for p in shards])
    return frames, read_parquet(folder / CLASSES_FILE, CLASSES_V1)


def _take_rows(views: list[np.ndarray], rows: np.ndarray, out: np.ndarray, axis1: list[int] | None = None) -> np.ndarray:
    """Copy rows ``rows`` (sorted indices over the concatenated ``views``) into ``out``,
    keeping only the ``axis1`` indices of the second axis if given."""
    start, filled = 0, 0
    for view in views:
        local = rows[(rows >= start) & (rows < start + len(view))] - start
        if len(local):
            whole = len(local) == len(view)  # no row copy where a chunk is kept whole
            block = view if whole else view[local]
            if axis1 is None:
                out[filled : filled + len(local)] = block
            else:
                np.take(block, axis1, axis=1, out=out[filled : filled + len(local)])
            filled += len(local)
        start += len(view)
    return out


def _decode_inputs(frames: pa.Table, rows: np.ndarray, stored: tuple[str, ...], channels: tuple[str, ...]) -> np.ndarray:
    """(len(rows), C, H, W) float32 inputs of those rows of ``frames``, with only ``channels``."""
    shapes = frames.column("input_shape").to_pylist()
    if len({tuple(s) for s in shapes}) > 1:
        raise SchemaError(f"preprocessed inputs have several shapes: {sorted({tuple(s) for s in shapes})}")
    if not shapes:
        return np.zeros((0, 3, 1, 1), "<f4")
    _, height, width = shapes[0]
    out = np.empty((len(rows), len(channels), height, width), "<f4")
    views = chunk_views(frames.column("input"), "<f4", tuple(shapes[0]))
    picked = [stored.index(c) for c in channels]
    return _take_rows(views, rows, out, None if picked == list(range(len(stored))) else picked)


class PreprocessedDataset(Dataset):
    """Network inputs and targets of a preprocessed folder, held in memory as tensors."""

    def __init__(self, folder: Path | str, target: str = "image", channels: tuple[str, ...] | None = None,
                 keep_episodes: Callable[[np.ndarray], np.ndarray] | None = None):
        """``keep_episodes``: a function of the episode numbers (N,) giving a boolean mask of the
        frames to keep, applied before the images are decoded (a 5 % split loads in a fraction
        of the time and memory)."""
        if target not in ("image", "pixels"):
            raise ValueError(f"target must be 'image' or 'pixels', not {target!r}")
        frames, classes = read_preprocessed(Path(folder))
        episodes = frames.column("episode").to_numpy()
        keep = np.ones(len(episodes), bool) if keep_episodes is None else np.asarray(keep_episodes(episodes), bool)
        self.target = target
        names = classes.sort_by("class_index").column("name").to_pylist()
        noise = names.index(NOISE) if NOISE in names else None
        if noise is not None and noise != len(names) - 1:
            raise SchemaError(f"{folder}: expected the noise class last in classes.parquet, found it at {noise}")
        names = names[:noise]
        # Rows are picked by index and only those images decoded: filtering the table would
        # copy every image blob once per filter.
        if target == "image":
            image_class = frames.column("image_class").to_numpy(zero_copy_only=False)
            labelled = ~np.isnan(image_class) if image_class.dtype.kind == "f" else np.ones(len(keep), bool)
            keep &= labelled
            if noise is not None:
                keep &= np.where(labelled, image_class, -1) != noise
            rows = np.flatnonzero(keep)
            # classifier classes are the modes only: class index - CLASS_FIRST_MODE
            self.classes = names[CLASS_FIRST_MODE:]
            self.y = torch.as_tensor(image_class[rows].astype(np.int64) - CLASS_FIRST_MODE, dtype=torch.int64)
        else:
            rows = np.flatnonzero(keep)
            self.classes = names
            shape = tuple(frames.column("mode_map_shape")[0].as_py()) if frames.num_rows else (1, 1)
            maps = _take_rows(chunk_views(frames.column("mode_map"), "u1", shape), rows, np.empty((len(rows), *shape), np.uint8))
            y = maps.astype(np.int64)
            if noise is not None:
                y[y == noise] = CLASS_IGNORE
            self.y = torch.as_tensor(y)
        self.episodes = episodes[rows]
        stored = tuple(frames.column("channels")[0].as_py().split(",")) if frames.num_rows else ()
        if channels is not None and frames.num_rows:
            missing = [c for c in channels if c not in stored]
            if missing:
                raise SchemaError(f"{folder}: the inputs hold channels {','.join(stored)}, not {','.join(missing)}; "
                                  "add them to tasks.<task>.preprocess.channels and rerun preprocess")
        self.channels = tuple(channels) if channels is not None and frames.num_rows else stored
        self.x = torch.from_numpy(_decode_inputs(frames, rows, stored, self.channels))

    def __len__(self) -> int:
        return len(self.y)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        return self.x[index], self.y[index]
