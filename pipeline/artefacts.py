"""Artefact I/O: Parquet and MCAP stamped with provenance, written atomically, read with checks.

Writes go to a temporary name in the destination folder and are renamed into place, so
a reader never meets a half-written file. A stage that writes a folder of several files
builds it under a hidden ``.NAME.partial-*`` folder and renames the whole folder at the
end (:func:`staged_dir`); after a ``kill -9`` only the hidden folder remains, which no
reader opens and the next run removes.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import SchemaError
from pipeline.provenance import METADATA_KEY, Provenance
from schemas.table import McapProfile, TableSchema


def _temporary_sibling(path: Path) -> Path:
    return path.parent / f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_sibling(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def remove_stale_partials(final: Path) -> None:
    """Delete leftovers of interrupted runs that would have produced ``final``."""
    for stale in final.parent.glob(f".{final.name}.partial-*"):
        shutil.rmtree(stale, ignore_errors=True)
    for stale in final.parent.glob(f".{final.name}.tmp-*"):
        stale.unlink(missing_ok=True)


@contextlib.contextmanager
def staged_dir(final: Path) -> Iterator[Path]:
    """Yield an empty hidden folder; on success it replaces ``final`` as a whole."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_partials(final)
    partial = final.parent / f".{final.name}.partial-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    partial.mkdir()
    try:
        yield partial
        if final.exists():
            shutil.rmtree(final)
        os.replace(partial, final)
    finally:
        if partial.exists():
            shutil.rmtree(partial, ignore_errors=True)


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
        from pipeline.mcap_io import read_mcap_provenance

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
