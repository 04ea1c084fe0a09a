"""Numpy views of Arrow binary columns of fixed-size arrays (pipeline/arrays.py)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from pipeline.arrays import chunk_views, row_views
from pipeline.errors import SchemaError

IMAGES = np.arange(4 * 2 * 3, dtype="<u2").reshape(4, 2, 3)


def _column(values: list, binary=pa.binary()) -> pa.ChunkedArray:
    return pa.chunked_array([pa.array(values[:2], binary), pa.array(values[2:], binary)])


@pytest.mark.parametrize("binary", [pa.binary(), pa.large_binary()])
def test_views_are_the_arrays_without_copies(binary):
    column = _column([image.tobytes() for image in IMAGES], binary)
    views = chunk_views(column, "<u2", (2, 3))
    assert [len(v) for v in views] == [2, 2] and np.array_equal(np.concatenate(views), IMAGES)
    assert not views[0].flags.owndata  # straight from Arrow's buffer
    rows = row_views(column, "<u2", (2, 3))
    assert all(np.array_equal(row, image) for row, image in zip(rows, IMAGES, strict=True))
    # A sliced column starts at its own offset.
    assert np.array_equal(chunk_views(pa.chunked_array([column.chunk(1).slice(1)]), "<u2", (2, 3))[0], IMAGES[3:])


def test_null_rows_are_none_where_allowed_and_an_error_elsewhere():
    column = _column([IMAGES[0].tobytes(), None, None, None])  # the second chunk is all nulls
    rows = row_views(column, "<u2", (2, 3), nullable=True)
    assert np.array_equal(rows[0], IMAGES[0]) and rows[1:] == [None, None, None]
    with pytest.raises(SchemaError, match="1 null values in a column of <u2 \\[2, 3\\] arrays"):
        row_views(column, "<u2", (2, 3))
    with pytest.raises(SchemaError, match="null values"):
        chunk_views(column, "<u2", (2, 3))


def test_a_value_of_another_size_names_the_sizes():
    column = _column([IMAGES[0].tobytes(), IMAGES[1].tobytes()[:-2], None, IMAGES[3].tobytes()])
    with pytest.raises(SchemaError, match=r"values of 12 bytes expected \(<u2 \[2, 3\]\), found \[10, 12\]"):
        row_views(column, "<u2", (2, 3), nullable=True)
