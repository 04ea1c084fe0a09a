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


# The columns the simulate stage fills for every task's episodes table, first and in this
# order (stages/placement/simulate.py sets seed and episode_seed; the task fills the rest).
SIMULATED_EPISODE_COLUMNS = (
    Column("episode", pa.int64(), "", "episode index within the task (0-based)"),
    Column("seed", pa.int64(), "", "global seed of the simulate stage"),
    Column("episode_seed", pa.int64(), "", "63-bit state drawn from SeedSequence(seed, task, episode)"),
    Column("status", pa.string(), "", "ok | diverged (NaN state) | left_world | timeout (no rest)"),
    Column("settle_time_s", pa.float64(), "s", "simulated time until every body came to rest (or the limit)"),
    Column("sim_steps", pa.int64(), "", "physics steps taken"),
    Column("n_objects", pa.int64(), "", "number of objects dropped"),
)
