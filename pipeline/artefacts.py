"""Artefact I/O: Parquet stamped with provenance, written atomically, read with checks.

Writes go through :mod:`pipeline.atomic`, so a reader never meets a half-written file.
:func:`read_provenance` reads the provenance of a Parquet or an MCAP artefact
(:mod:`pipeline.mcap_io`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.atomic import atomic_path
from pipeline.errors import SchemaError
from pipeline.mcap_io import read_mcap_provenance
from pipeline.provenance import METADATA_KEY, Provenance
from schemas.table import McapProfile, TableSchema


def _conform(table: pa.Table, schema: TableSchema, path: Path) -> pa.Table:
    """``table`` with exactly the schema's columns, order and types (units attached)."""
    expected = schema.column_names()
    missing = [c for c in expected if c not in table.column_names]
    extra = [c for c in table.column_names if c not in expected]
    if missing or extra:
        raise SchemaError(
            f"{path}: table does not match {schema.id}: missing columns {missing}, unexpected {extra}"
        )
    return table.select(expected).cast(schema.arrow())


def write_parquet(path: Path, table: pa.Table, schema: TableSchema, provenance: Provenance) -> Path:
    """Write ``table`` as ``schema`` with ``provenance`` in its key-value metadata, atomically."""
    path = Path(path)
    table = _conform(table, schema, path)
    stamped = provenance.for_schema(schema.name, schema.version)
    table = table.replace_schema_metadata({METADATA_KEY: stamped.to_json()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return path


def read_provenance(path: Path) -> Provenance:
    """The provenance of a Parquet or MCAP artefact; a file without one is a SchemaError."""
    path = Path(path)
    if not path.exists():
        raise SchemaError(f"{path}: artefact not found; run the stage that produces it first")
    if path.suffix == ".mcap":
        return read_mcap_provenance(path)
    try:
        meta = pq.read_schema(path).metadata or {}
    except (pa.ArrowInvalid, OSError) as error:
        raise SchemaError(f"{path}: not a readable Parquet file ({error})") from None
    text = meta.get(METADATA_KEY.encode())
    if text is None:
        raise SchemaError(f"{path}: no outcome-factory provenance; not an artefact of this pipeline")
    return Provenance.from_json(text.decode())


def check_schema(path: Path, found: Provenance, expected: TableSchema | McapProfile) -> None:
    """Fail, naming the file, when ``found`` is not ``expected``'s name and version."""
    if (found.schema, found.schema_version) != (expected.name, expected.version):
        raise SchemaError(
            f"{path}: found schema {found.schema}@{found.schema_version}, expected {expected.id}; "
            f"rebuild it with the current code (dvc repro, or outcome run {found.stage})"
        )


def read_parquet(path: Path, schema: TableSchema) -> pa.Table:
    """Read a Parquet artefact after checking its schema name and version."""
    path = Path(path)
    check_schema(path, read_provenance(path), schema)
    return pq.read_table(path)


def table_digest(table: pa.Table) -> str:
    """sha256 of a table's data (column names, types and values), not of its metadata."""
    table = table.replace_schema_metadata(None)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        for batch in table.combine_chunks().to_batches():
            writer.write_batch(batch)
    return hashlib.sha256(sink.getvalue().to_pybytes()).hexdigest()
