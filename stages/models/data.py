"""``PreprocessedDataset``: a ``torch.utils.data.Dataset`` over ``datasets/<task>/preprocessed/``.

Any ML engineer can use it without the rest of the pipeline::

    from stages.models.data import PreprocessedDataset
    data = PreprocessedDataset("datasets/cuboid_placement_single/preprocessed", target="image")
    x, y = data[0]          # x: float32 (channels, H, W) in [-1, 1]; y: class index (int64)
    data.classes            # class names; the image classes are the modes

``target="image"`` gives the judged object's mode (frames with exactly one judged object),
``target="pixels"`` the per-pixel class map (int64 H x W, 255 = ignore) for segmentation,
over every frame. ``channels=("gx", "gy", "depth")`` keeps those input channels only, in
that order (the folder must hold them: ``preprocess.task_channels``). DBSCAN's outliers (``noise``) are no mode: images of a noise placement
are left out, and noise pixels are ignored.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import torch
from torch.utils.data import Dataset

from pipeline.artefacts import read_parquet
from pipeline.errors import SchemaError
from schemas.depth import CLASS_FIRST_MODE, CLASS_IGNORE, CLASSES_V1, PREPROCESSED_V1
from schemas.modes import NOISE

CLASSES_FILE = "classes.parquet"


def read_preprocessed(folder: Path) -> tuple[pa.Table, pa.Table]:
    """(frames table of every shard in order, classes table) of a preprocessed folder."""
    folder = Path(folder)
    shards = sorted(p for p in folder.glob("*.parquet") if p.name != CLASSES_FILE)
    if not shards:
        raise SchemaError(f"{folder}: no preprocessed shards; run the preprocess stage first")
    frames = pa.concat_tables([read_parquet(p, PREPROCESSED_V1) for p in shards])
    return frames, read_parquet(folder / CLASSES_FILE, CLASSES_V1)


def _decode_inputs(frames: pa.Table) -> np.ndarray:
    shapes = frames.column("input_shape").to_pylist()
    if len({tuple(s) for s in shapes}) > 1:
        raise SchemaError(f"preprocessed inputs have several shapes: {sorted({tuple(s) for s in shapes})}")
    data = b"".join(v.as_py() for v in frames.column("input"))
    return np.frombuffer(data, "<f4").reshape(len(shapes), *shapes[0]) if shapes else np.zeros((0, 3, 1, 1), "<f4")


class PreprocessedDataset(Dataset):
    """Network inputs and targets of a preprocessed folder, held in memory as tensors."""

    def __init__(self, folder: Path | str, target: str = "image", channels: tuple[str, ...] | None = None):
        if target not in ("image", "pixels"):
            raise ValueError(f"target must be 'image' or 'pixels', not {target!r}")
        frames, classes = read_preprocessed(Path(folder))
        self.target = target
        names = classes.sort_by("class_index").column("name").to_pylist()
        noise = names.index(NOISE) if NOISE in names else None
        if noise is not None and noise != len(names) - 1:
            raise SchemaError(f"{folder}: expected the noise class last in classes.parquet, found it at {noise}")
        names = names[:noise]
        if target == "image":
            frames = frames.filter(pc.is_valid(frames.column("image_class")))
            if noise is not None:
                frames = frames.filter(pc.not_equal(frames.column("image_class"), noise))
            # classifier classes are the modes only: class index - CLASS_FIRST_MODE
            self.classes = names[CLASS_FIRST_MODE:]
            self.y = torch.as_tensor(frames.column("image_class").to_numpy() - CLASS_FIRST_MODE, dtype=torch.int64)
        else:
            self.classes = names
            maps = b"".join(v.as_py() for v in frames.column("mode_map"))
            h, w = frames.column("mode_map_shape")[0].as_py() if frames.num_rows else (1, 1)
            y = np.frombuffer(maps, np.uint8).reshape(-1, h, w).astype(np.int64)
            if noise is not None:
                y[y == noise] = CLASS_IGNORE
            self.y = torch.as_tensor(y)
        self.episodes = frames.column("episode").to_numpy()
        stored = tuple(frames.column("channels")[0].as_py().split(",")) if frames.num_rows else ()
        x = _decode_inputs(frames)
        if channels is not None and frames.num_rows and tuple(channels) != stored:
            missing = [c for c in channels if c not in stored]
            if missing:
                raise SchemaError(f"{folder}: the inputs hold channels {','.join(stored)}, not {','.join(missing)}; "
                                  "add them to preprocess.task_channels for this task and rerun preprocess")
            x = x[:, [stored.index(c) for c in channels]]  # fancy indexing: a writable copy
        else:
            x = x.copy()  # the decoded buffer is read-only
        self.channels = tuple(channels) if channels is not None and frames.num_rows else stored
        self.x = torch.from_numpy(x)

    def __len__(self) -> int:
        return len(self.y)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        return self.x[index], self.y[index]
