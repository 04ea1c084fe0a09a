"""``outcome show PATH``: what an artefact is, who made it and how big it is.

A folder is checked against its manifest first (every file present, none extra, sizes and
sha256 equal), and a file against its folder's; ``outcome verify`` also decodes every page
and chunk.
"""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path

import pyarrow.parquet as pq
from rich.console import Console
from rich.table import Table
from rich.text import Text

from pipeline.artefacts import read_provenance
from pipeline.errors import SchemaError
from pipeline.manifest import check_listed_file, find_manifest_folder, folder_manifest
from pipeline.mcap_io import summarise_mcap
from pipeline.provenance import Provenance

ARTEFACT_SUFFIXES = (".parquet", ".mcap")


def _provenance_table(path: Path, provenance: Provenance) -> Table:
    table = Table(title=Text(str(path)), show_header=False, title_justify="left")
    table.add_row("schema", Text(f"{provenance.schema}@{provenance.schema_version}"))
    table.add_row("stage", Text(provenance.stage))
    table.add_row("package", Text(provenance.package_version))
    table.add_row("git revision", Text(provenance.git_revision))
    table.add_row("params hash", Text(provenance.params_hash))
    for name, digest in sorted(provenance.inputs.items()):
        table.add_row("input", Text(f"{name}  sha256:{digest[:16]}"))
    return table


def _show_parquet(path: Path, console: Console) -> None:
    console.print(_provenance_table(path, read_provenance(path)))
    meta = pq.read_metadata(path)
    schema = pq.read_schema(path)
    console.print(f"rows: {meta.num_rows}   columns: {meta.num_columns}   row groups: {meta.num_row_groups}")
    columns = Table("column", "type", "unit", "meaning")
    for field in schema:
        info = field.metadata or {}
        columns.add_row(Text(field.name), Text(str(field.type)), Text(info.get(b"unit", b"").decode()),
                        Text(info.get(b"doc", b"").decode()))
    console.print(columns)


def _show_mcap(path: Path, console: Console) -> None:
    console.print(_provenance_table(path, read_provenance(path)))
    summary = summarise_mcap(path)
    span = timedelta(microseconds=(summary.end_ns - summary.start_ns) / 1000)
    console.print(Text(f"profile: {summary.profile}   duration: {span}   metadata: {', '.join(summary.metadata_names)}"))
    topics = Table("topic", "schema", "messages")
    for topic, count in sorted(summary.messages_per_topic.items()):
        topics.add_row(Text(topic), Text(summary.schema_per_topic.get(topic, "?")), str(count))
    console.print(topics)


def show(path: Path, console: Console) -> None:
    """Print schema, provenance and counts of ``path`` (a file, or every artefact under a folder)."""
    path = Path(path)
    if not path.exists():
        raise SchemaError(f"{path}: no such file or folder")
    if path.is_dir():
        if find_manifest_folder(path) is not None:
            folder_manifest(path, hashed=True)
        files = sorted(p for p in path.rglob("*") if p.suffix in ARTEFACT_SUFFIXES and not p.name.startswith("."))
        if not files:
            raise SchemaError(f"{path}: no .parquet or .mcap artefacts in this folder")
        mcaps = [p for p in files if p.suffix == ".mcap"]
        for file in [p for p in files if p.suffix != ".mcap"] + mcaps[:1]:
            show(file, console)
        if len(mcaps) > 1:
            console.print(Text(f"... and {len(mcaps) - 1} more MCAP shards like {mcaps[0].name}"))
        return
    if path.suffix in ARTEFACT_SUFFIXES:
        check_listed_file(path, hashed=True)
    if path.suffix == ".parquet":
        _show_parquet(path, console)
    elif path.suffix == ".mcap":
        _show_mcap(path, console)
    else:
        raise SchemaError(f"{path}: not an artefact (expected .parquet or .mcap)")
