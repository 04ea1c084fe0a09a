"""A shard file with another provenance: the bytes it would have had, had it been made now.

A stored shard (:mod:`pipeline.shard_store`) was stamped when it was made, with that run's
params hash, input hashes and git revision. Reused in a later run, it gets that run's
provenance, and its bytes then equal those of a shard made fresh by that run: everything
but the provenance is a function of the shard's key.

- Parquet (:func:`restamp_parquet`): the provenance lives in the footer only (the
  key-value metadata and the Arrow schema Arrow stores there), after every data page, so
  the pages are kept as they are and the footer is written anew by Arrow, as
  :func:`pyarrow.parquet.write_table` writes it. No page is decoded.
- MCAP (:func:`restamp_mcap`): the provenance is a metadata record near the start, and the
  summary's offsets follow it, so the file is written again by the same MCAP writer from its
  own records: the same schemas, channels, messages, metadata and chunk boundaries, with the
  provenance record replaced. The chunks are decompressed and compressed again.
"""

from __future__ import annotations

import hashlib
import io

import pyarrow as pa
import pyarrow.parquet as pq
from mcap.records import Channel, DataEnd, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from pipeline.errors import SchemaError
from pipeline.provenance import METADATA_KEY, Provenance
from schemas.table import McapProfile, TableSchema

PARQUET_MAGIC = b"PAR1"


def restamp_parquet(data: bytes, schema: TableSchema, provenance: Provenance) -> bytes:
    """``data`` (a Parquet file of ``schema`` written by :func:`pipeline.artefacts.write_parquet`
    or :func:`stages.imaging.depth_mcap.parquet_bytes`) stamped with ``provenance`` instead.

    Raises:
        SchemaError: ``data`` is not a Parquet file.
    """
    if len(data) < 12 or data[:4] != PARQUET_MAGIC or data[-4:] != PARQUET_MAGIC:
        raise SchemaError("not a Parquet file (no PAR1 magic at both ends)")
    footer = int.from_bytes(data[-8:-4], "little")
    pages = data[: len(data) - 8 - footer]
    stamped = provenance.for_schema(schema.name, schema.version)
    arrow = schema.arrow().with_metadata({METADATA_KEY: stamped.to_json()})
    sink = io.BytesIO()
    pq.write_metadata(arrow, sink, metadata_collector=[pq.read_metadata(pa.BufferReader(data))])
    # write_metadata writes PAR1, the footer, its length and PAR1: the file's tail without its head.
    return pages + sink.getvalue()[len(PARQUET_MAGIC):]


def restamp_mcap(data: bytes, profile: McapProfile, provenance: Provenance,
                 chunk_size: int = 1024 * 1024) -> bytes:
    """``data`` (an MCAP file of :class:`pipeline.mcap_io.McapShardWriter`, whose writer settings
    ``chunk_size`` and zstd chunks are) with its provenance record replaced by ``provenance``.

    Raises:
        SchemaError: ``data`` is not such an MCAP file.
    """
    stamped = {"provenance": provenance.for_schema(profile.name, profile.version).to_json()}
    out = io.BytesIO()
    writer = McapWriter(out, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_crcs=True)
    ended = False
    for record in StreamReader(io.BytesIO(data), skip_magic=False).records:
        if isinstance(record, Header):
            writer.start(profile=record.profile, library=record.library)
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, stamped if record.name == METADATA_KEY else record.metadata)
        elif isinstance(record, Schema):
            if writer.register_schema(record.name, record.encoding, record.data) != record.id:
                raise SchemaError(f"schema {record.name!r}: its id {record.id} is not the order it came in")
        elif isinstance(record, Channel):
            channel = writer.register_channel(record.topic, record.message_encoding, record.schema_id, record.metadata)
            if channel != record.id:
                raise SchemaError(f"channel {record.topic!r}: its id {record.id} is not the order it came in")
        elif isinstance(record, Message):
            writer.add_message(record.channel_id, record.log_time, record.data, record.publish_time, record.sequence)
        elif isinstance(record, DataEnd):
            ended = True
            break
    if not ended:
        raise SchemaError("not a whole MCAP file (no data end record)")
    writer.finish()
    return out.getvalue()


def parquet_content_digest(data: bytes) -> str:
    """sha256 of a Parquet file's data pages and row-group layout: what :func:`restamp_parquet`
    keeps, so the same for a file whatever provenance it carries.

    Raises:
        SchemaError: ``data`` is not a Parquet file.
    """
    if len(data) < 12 or data[:4] != PARQUET_MAGIC or data[-4:] != PARQUET_MAGIC:
        raise SchemaError("not a Parquet file (no PAR1 magic at both ends)")
    footer = int.from_bytes(data[-8:-4], "little")
    meta = pq.read_metadata(pa.BufferReader(data))
    layout = [meta.num_rows, [meta.row_group(i).num_rows for i in range(meta.num_row_groups)]]
    digest = hashlib.sha256(data[: len(data) - 8 - footer])
    digest.update(repr(layout).encode())
    return digest.hexdigest()
