"""Numpy views of Arrow binary columns whose every value is one fixed-size array (the images
of the depth and preprocessed tables), read straight from Arrow's value buffers.

Going through ``value.as_py()`` instead makes a Python ``bytes`` object per image, which
costs several times the read itself (docs/performance.md, "Measured choices").
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from pipeline.errors import SchemaError


def _offsets(chunk: pa.Array) -> np.ndarray:
    """The value offsets of a binary chunk, ``len(chunk) + 1`` of them (bytes)."""
    offsets_type = np.int64 if pa.types.is_large_binary(chunk.type) else np.int32
    return np.frombuffer(chunk.buffers()[1], offsets_type)[chunk.offset : chunk.offset + len(chunk) + 1]


def _check_sizes(sizes: np.ndarray, size: int, dtype: str, shape: tuple[int, ...]) -> None:
    if np.any(sizes != size):
        raise SchemaError(f"values of {size} bytes expected ({dtype} {list(shape)}), found {sorted(set(sizes.tolist()))[:5]}")


def chunk_views(column: pa.ChunkedArray, dtype: str, shape: tuple[int, ...]) -> list[np.ndarray]:
    """Views (rows, *shape) of a column without nulls, one per non-empty chunk (no copies: do not write to them)."""
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize
    views = []
    for chunk in column.chunks:
        if len(chunk) == 0:
            continue
        if chunk.null_count:
            raise SchemaError(f"{chunk.null_count} null values in a column of {dtype} {list(shape)} arrays")
        offsets = _offsets(chunk)
        _check_sizes(np.diff(offsets), size, dtype, shape)
        data = np.frombuffer(chunk.buffers()[2], np.uint8)[offsets[0] : offsets[-1]]
        views.append(data.view(dtype).reshape(len(chunk), *shape))
    return views


def row_views(column: pa.ChunkedArray, dtype: str, shape: tuple[int, ...], nullable: bool = False) -> list[np.ndarray | None]:
    """One ``shape`` view per row (no copy); with ``nullable``, None for a null row (else an error)."""
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize
    rows: list[np.ndarray | None] = []
    for chunk in column.chunks:
        if chunk.null_count and not nullable:
            raise SchemaError(f"{chunk.null_count} null values in a column of {dtype} {list(shape)} arrays")
        if chunk.null_count == 0:
            rows.extend(chunk_views(pa.chunked_array([chunk], chunk.type), dtype, shape)[0] if len(chunk) else [])
        elif chunk.null_count == len(chunk):  # e.g. no frame before the release: no data buffer either
            rows.extend([None] * len(chunk))
        else:
            offsets = _offsets(chunk)
            valid = chunk.is_valid().to_numpy(zero_copy_only=False)
            _check_sizes(np.diff(offsets)[valid], size, dtype, shape)
            data = chunk.buffers()[2]
            rows.extend(np.frombuffer(data, dtype, count=size // np.dtype(dtype).itemsize, offset=int(o)).reshape(shape)
                        if ok else None for o, ok in zip(offsets[:-1], valid))
    return rows
