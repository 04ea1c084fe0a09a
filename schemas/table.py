"""Declarative table schemas: named, versioned, with the unit of every physical column.

A schema is data. ``pipeline.artefacts`` uses it to check and stamp Parquet files; the
units travel in each Arrow field's metadata (``unit``) and ``outcome show`` prints them.
Bump ``version`` on any change a reader could notice (a column added, removed, renamed,
retyped or given another meaning) and add a line to ``notes``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pyarrow as pa


@dataclass(frozen=True)
class Column:
    """One column: name, Arrow type, unit ("" for dimensionless or categorical) and meaning."""

    name: str
    type: pa.DataType
    unit: str
    doc: str


@dataclass(frozen=True)
class TableSchema:
    """A named, versioned table layout."""

    name: str
    version: int
    columns: tuple[Column, ...]
    doc: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def id(self) -> str:
        """``name@version``, as printed in errors and by ``outcome show``."""
        return f"{self.name}@{self.version}"

    def column_names(self) -> list[str]:
        return [c.name for c in self.columns]

    def arrow(self) -> pa.Schema:
        """The Arrow schema, each field carrying its unit and doc as metadata."""
        return pa.schema(
            [pa.field(c.name, c.type, metadata={"unit": c.unit, "doc": c.doc}) for c in self.columns]
        )


@dataclass(frozen=True)
class McapProfile:
    """A named, versioned MCAP layout: the topics and their Foxglove schemas."""

    name: str
    version: int
    topics: tuple[tuple[str, str, str], ...]  # (topic, message schema, meaning)
    doc: str = ""

    @property
    def id(self) -> str:
        return f"{self.name}@{self.version}"
