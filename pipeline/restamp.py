"""A shard file with another provenance: the bytes it would have had, had it been made now.

A stored shard (:mod:`pipeline.shard_store`) was stamped when it was made, with that run's
params hash, input hashes and git revision. Reused in a later run, it gets that run's
provenance, and its bytes then equal those of a shard made fresh by that run: everything
but the provenance is a function of the shard's key.

- Parquet (:func:`restamp_parquet`): the provenance lives in the footer only (the
  key-value metadata and the Arrow schema Arrow stores there), after every data page, so
  the pages are kept as they are and the footer is written anew by Arrow, as
  :func:`pyarrow.parquet.write_table` writes it. No page is decoded.
- MCAP (:func:`restamp_mcap`): the provenance is a metadata record near the start; it is
  replaced, the records after it are kept byte for byte, and the summary's offsets, the
  footer and the CRCs are written as the MCAP writer writes them for the new length. No
  chunk is decompressed.
"""

from __future__ import annotations

import hashlib
import io
import struct
import zlib
from collections.abc import Iterator
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import ChunkIndex, DataEnd, Footer, Metadata, MetadataIndex, SummaryOffset

from pipeline.errors import SchemaError
from pipeline.provenance import METADATA_KEY, Provenance
from schemas.table import McapProfile, TableSchema

PARQUET_MAGIC = b"PAR1"
MCAP_MAGIC = b"\x89MCAP0\r\n"


def _footer_start(data: bytes) -> int:
    """Where a Parquet file's footer begins: every byte before it is a page (or the head magic)."""
    if len(data) < 12 or data[:4] != PARQUET_MAGIC or data[-4:] != PARQUET_MAGIC:
        raise SchemaError("not a Parquet file (no PAR1 magic at both ends)")
    return len(data) - 8 - int.from_bytes(data[-8:-4], "little")


def restamp_parquet(data: bytes, schema: TableSchema, provenance: Provenance) -> bytes:
    """``data`` (a Parquet file of ``schema`` written by :func:`pipeline.artefacts.write_parquet`
    or :func:`stages.imaging.depth_mcap.parquet_bytes`) stamped with ``provenance`` instead.

    Raises:
        SchemaError: ``data`` is not a Parquet file.
    """
    pages = data[:_footer_start(data)]
    stamped = provenance.for_schema(schema.name, schema.version)
    arrow = schema.arrow().with_metadata({METADATA_KEY: stamped.to_json()})
    sink = io.BytesIO()
    pq.write_metadata(arrow, sink, metadata_collector=[pq.read_metadata(pa.BufferReader(data))])
    # write_metadata writes PAR1, the footer, its length and PAR1: the file's tail without its head.
    return pages + sink.getvalue()[len(PARQUET_MAGIC):]


def _records(data: bytes) -> Iterator[tuple[int, int, int]]:
    """(opcode, start, end) of every record of an MCAP file, up to and with its footer."""
    pos = len(MCAP_MAGIC)
    while pos + 9 <= len(data) - len(MCAP_MAGIC):
        opcode, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], "little")
        end = pos + 9 + length
        if end > len(data) - len(MCAP_MAGIC):
            break
        yield opcode, pos, end
        if opcode == Opcode.FOOTER:
            return
        pos = end
    raise SchemaError("not a whole MCAP file (its records run out before a footer)")


def _read(record_type: Any, data: bytes, start: int, end: int) -> Any:
    return record_type.read(ReadDataStream(io.BytesIO(data[start + 9:end])))


def _record_bytes(record: Any) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return bytes(builder.end())


def restamp_mcap(data: bytes, profile: McapProfile, provenance: Provenance) -> bytes:
    """``data`` (an MCAP file of :class:`pipeline.mcap_io.McapShardWriter`) with its provenance
    record replaced by ``provenance``: the bytes the writer would have written with it.

    The records after the provenance record move by the change in its length: the summary's
    chunk, metadata and group offsets, the footer's offsets and the summary CRC (and a data
    section CRC, where one was written) are written anew; no chunk is touched.

    Raises:
        SchemaError: ``data`` is not such an MCAP file.
    """
    if len(data) < 2 * len(MCAP_MAGIC) or data[:len(MCAP_MAGIC)] != MCAP_MAGIC or data[-len(MCAP_MAGIC):] != MCAP_MAGIC:
        raise SchemaError("not an MCAP file (no MCAP magic at both ends)")
    records = list(_records(data))
    stamp = next(((start, end, meta) for opcode, start, end in records if opcode == Opcode.METADATA
                  for meta in [_read(Metadata, data, start, end)] if meta.name == METADATA_KEY), None)
    if stamp is None:
        raise SchemaError("an MCAP file without a provenance record")
    at, old_end, old = stamp
    replaced = _record_bytes(Metadata(name=METADATA_KEY, metadata={
        **old.metadata, "provenance": provenance.for_schema(profile.name, profile.version).to_json()}))
    delta = len(replaced) - (old_end - at)

    def moved(offset: int) -> int:
        return offset + delta if offset > at else offset

    footer_start = records[-1][1]
    footer = _read(Footer, data, footer_start, records[-1][2])
    summary_start = footer.summary_start or footer_start
    out = bytearray(data[:at]) + replaced + data[old_end:summary_start]
    data_end = next((s, e) for opcode, s, e in records if opcode == Opcode.DATA_END)
    if _read(DataEnd, data, *data_end).data_section_crc:
        new_start = moved(data_end[0])
        crc = zlib.crc32(bytes(out[:new_start]))
        out[new_start:new_start + len(_record_bytes(DataEnd(crc)))] = _record_bytes(DataEnd(crc))
    new_summary_start = len(out)
    for opcode, start, end in records[:-1]:
        if start < summary_start:
            continue
        if opcode == Opcode.CHUNK_INDEX:
            index = _read(ChunkIndex, data, start, end)
            index.chunk_start_offset = moved(index.chunk_start_offset)
            index.message_index_offsets = {k: moved(v) for k, v in index.message_index_offsets.items()}
            out += _record_bytes(index)
        elif opcode == Opcode.METADATA_INDEX:
            index = _read(MetadataIndex, data, start, end)
            out += _record_bytes(MetadataIndex(offset=moved(index.offset), name=index.name,
                                               length=len(replaced) if index.offset == at else index.length))
        elif opcode == Opcode.ATTACHMENT_INDEX:
            raise SchemaError("an MCAP file with attachments; shard files have none")
        elif opcode == Opcode.SUMMARY_OFFSET:
            group = _read(SummaryOffset, data, start, end)
            group.group_start = moved(group.group_start)
            out += _record_bytes(group)
        else:
            out += data[start:end]
    offsets = moved(footer.summary_offset_start) if footer.summary_offset_start else 0
    first = new_summary_start if footer.summary_start else 0
    crc = 0
    if footer.summary_crc:
        crc = zlib.crc32(bytes(out[new_summary_start:]))
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, first, offsets), crc)
    out += _record_bytes(Footer(summary_start=first, summary_offset_start=offsets, summary_crc=crc))
    return bytes(out + MCAP_MAGIC)


def parquet_content_digest(data: bytes) -> str:
    """sha256 of a Parquet file's data pages and row-group layout: what :func:`restamp_parquet`
    keeps, so the same for a file whatever provenance it carries.

    Raises:
        SchemaError: ``data`` is not a Parquet file.
    """
    pages = _footer_start(data)
    meta = pq.read_metadata(pa.BufferReader(data))
    layout = [meta.num_rows, [meta.row_group(i).num_rows for i in range(meta.num_row_groups)]]
    digest = hashlib.sha256(memoryview(data)[:pages])
    digest.update(repr(layout).encode())
    return digest.hexdigest()
