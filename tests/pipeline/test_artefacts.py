"""Artefact I/O: provenance stamps, schema checks, atomic writes, staged folders."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pyarrow as pa
import pytest

from pipeline.artefacts import read_parquet, read_provenance, table_digest, write_parquet
from pipeline.atomic import staged_dir
from pipeline.errors import SchemaError
from pipeline.provenance import Provenance
from schemas.table import Column, TableSchema

V1 = TableSchema("demo.table", 1, (Column("x_m", pa.float64(), "m", "a length"), Column("n", pa.int64(), "", "a count")))
V2 = TableSchema("demo.table", 2, V1.columns)
OTHER = TableSchema("demo.other", 1, V1.columns)


def _table() -> pa.Table:
    return pa.table({"x_m": [0.5, 1.5], "n": [1, 2]})


def _provenance() -> Provenance:
    return Provenance("", 0, "demo", "abc123", {"in.parquet": "f" * 64})


def test_round_trip_carries_provenance_and_units(tmp_path):
    path = write_parquet(tmp_path / "t.parquet", _table(), V1, _provenance())
    found = read_provenance(path)
    assert (found.schema, found.schema_version, found.stage, found.params_hash) == ("demo.table", 1, "demo", "abc123")
    assert found.inputs == {"in.parquet": "f" * 64}
    assert found.package_version and found.git_revision
    table = read_parquet(path, V1)
    assert table.schema.field("x_m").metadata[b"unit"] == b"m"
    assert table.column("n").to_pylist() == [1, 2]


@pytest.mark.parametrize("expected", [V2, OTHER])
def test_reader_rejects_another_schema_naming_file_found_expected(tmp_path, expected):
    path = write_parquet(tmp_path / "t.parquet", _table(), V1, _provenance())
    with pytest.raises(SchemaError) as error:
        read_parquet(path, expected)
    message = str(error.value)
    assert str(path) in message and "found schema demo.table@1" in message and f"expected {expected.id}" in message


def test_missing_and_foreign_files_are_schema_errors(tmp_path):
    with pytest.raises(SchemaError, match="not found"):
        read_parquet(tmp_path / "absent.parquet", V1)
    (tmp_path / "junk.parquet").write_bytes(b"not parquet")
    with pytest.raises(SchemaError, match="not a readable Parquet file"):
        read_parquet(tmp_path / "junk.parquet", V1)
    import pyarrow.parquet as pq

    pq.write_table(_table(), tmp_path / "plain.parquet")
    with pytest.raises(SchemaError, match="no outcome-factory provenance"):
        read_parquet(tmp_path / "plain.parquet", V1)


def test_writer_checks_columns(tmp_path):
    with pytest.raises(SchemaError, match=r"missing columns \['n'\]"):
        write_parquet(tmp_path / "t.parquet", pa.table({"x_m": [1.0]}), V1, _provenance())
    assert not list(tmp_path.iterdir())


def test_failed_write_keeps_the_previous_file_and_no_temporary(tmp_path, monkeypatch):
    path = write_parquet(tmp_path / "t.parquet", _table(), V1, _provenance())
    before = path.read_bytes()
    import pyarrow.parquet as pq

    def explode(table, where, **kwargs):
        open(where, "wb").write(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", explode)
    with pytest.raises(OSError):
        write_parquet(path, _table(), V1, _provenance())
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]


def test_staged_dir_replaces_whole_or_not_at_all(tmp_path):
    final = tmp_path / "out"
    with staged_dir(final) as partial:
        (partial / "a.txt").write_text("1")
        assert not final.exists()
    assert (final / "a.txt").read_text() == "1"
    with pytest.raises(RuntimeError):
        with staged_dir(final) as partial:
            (partial / "b.txt").write_text("2")
            raise RuntimeError("interrupted")
    assert sorted(p.name for p in final.iterdir()) == ["MANIFEST.json", "a.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_stale_partials_are_removed_only_when_their_owner_is_dead(tmp_path):
    finished = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True, check=True)
    dead = int(finished.stdout)
    stale = tmp_path / f".out.partial-{dead}@{socket.gethostname()}-0badc0de"
    legacy = tmp_path / f".out.partial-{dead}-0badc0de"  # the names before the host was recorded
    live = tmp_path / f".out.partial-{os.getpid()}@{socket.gethostname()}-feedf00d"
    for folder in (stale, legacy, live):
        folder.mkdir()
        (folder / "shard-00000.mcap").write_bytes(b"half")
    with staged_dir(tmp_path / "out"):
        pass
    assert not stale.exists() and not legacy.exists()
    assert (live / "shard-00000.mcap").read_bytes() == b"half"


def test_table_digest_ignores_metadata_and_chunking():
    table = _table()
    chunked = pa.concat_tables([table.slice(0, 1), table.slice(1)])
    assert table_digest(table) == table_digest(chunked.replace_schema_metadata({"k": "v"}))
    assert table_digest(table) != table_digest(pa.table({"x_m": [0.5, 1.6], "n": [1, 2]}))
