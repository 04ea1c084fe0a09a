"""Artefact I/O: Parquet stamped with provenance, written atomically, read with checks.

Writes go through :mod:`pipeline.atomic`, so a reader never meets a half-written file.
Every data page carries a CRC32 (``write_page_checksum``) that every read checks, so a
flipped byte is an error, not a wrong number. :func:`read_parquet` also checks the file
against the manifest of the folder holding it (:mod:`pipeline.manifest`), when it lies in
one. :func:`read_provenance` reads the provenance of a Parquet or an MCAP artefact
(:mod:`pipeline.mcap_io`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.atomic import atomic_path
from pipeline.errors import SchemaError
from pipeline.manifest import check_listed_file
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
        pq.write_table(table, tmp, compression="zstd", write_page_checksum=True)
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
    try:
        return Provenance.from_json(text.decode())
    except UnicodeDecodeError as error:
        raise SchemaError(f"{path}: provenance is not UTF-8 text ({error})") from None
    except SchemaError as error:
        raise SchemaError(f"{path}: {error}") from None


def check_schema(path: Path, found: Provenance, expected: TableSchema | McapProfile) -> None:
    """Fail, naming the file, when ``found`` is not ``expected``'s name and version."""
    if (found.schema, found.schema_version) != (expected.name, expected.version):
        raise SchemaError(
            f"{path}: found schema {found.schema}@{found.schema_version}, expected {expected.id}; "
            f"rebuild it with the current code (dvc repro, or outcome run {found.stage})"
        )


def read_parquet(path: Path, schema: TableSchema, columns: list[str] | None = None) -> pa.Table:
    """Read a Parquet artefact (only ``columns`` when given) after checking its schema name and
    version, and its size and sha256 against its folder's manifest when it lies in one.

    Raises:
        SchemaError: The file is missing, of another schema, not in (or changed since) its
            folder's manifest, or a data page fails its checksum.
    """
    path = Path(path)
    check_schema(path, read_provenance(path), schema)
    check_listed_file(path, hashed=True)
    try:
        return pq.read_table(path, columns=columns, page_checksum_verification=True)
    except (pa.ArrowInvalid, OSError) as error:
        raise SchemaError(f"{path}: corrupt Parquet data ({error}); rebuild it, 'outcome verify' lists every "
                          "damaged file") from None


def table_digest(table: pa.Table) -> str:
    """sha256 of a table's data (column names, types and values), not of its metadata."""
    table = table.replace_schema_metadata(None)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        for batch in table.combine_chunks().to_batches():
            writer.write_batch(batch)
    return hashlib.sha256(sink.getvalue().to_pybytes()).hexdigest()
