"""MCAP shards with Foxglove protobuf messages, stamped with provenance.

Shards are serialised in memory (on the dask worker) and written by the client with
:func:`write_bytes_atomic`, so a stage works the same on a remote cluster with no shared
file system.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_protobuf.writer import Writer

from pipeline.errors import SchemaError
from pipeline.provenance import METADATA_KEY, Provenance
from schemas.table import McapProfile


class McapShardWriter:
    """Collects protobuf messages into an in-memory MCAP file (zstd chunks)."""

    def __init__(self, profile: McapProfile, provenance: Provenance) -> None:
        self._buffer = io.BytesIO()
        self._writer = Writer(self._buffer, profile=profile.id)
        stamped = provenance.for_schema(profile.name, profile.version)
        self._writer.add_metadata(METADATA_KEY, {"provenance": stamped.to_json()})

    def write(self, topic: str, message: object, time_ns: int) -> None:
        """Log ``message`` on ``topic`` at ``time_ns`` (log and publish time)."""
        self._writer.write_message(topic, message, log_time=time_ns, publish_time=time_ns)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def finish(self) -> bytes:
        """Close the file and return its bytes."""
        self._writer.finish()
        return self._buffer.getvalue()


def read_mcap_provenance(path: Path) -> Provenance:
    """The provenance record of an MCAP artefact."""
    try:
        with open(path, "rb") as handle:
            for record in make_reader(handle).iter_metadata():
                if record.name == METADATA_KEY:
                    return Provenance.from_json(record.metadata["provenance"])
    except SchemaError as error:
        raise SchemaError(f"{path}: {error}") from None
    except (McapError, OSError, KeyError, ValueError) as error:
        raise SchemaError(f"{path}: not a readable MCAP artefact ({error})") from None
    raise SchemaError(f"{path}: no outcome-factory provenance record; not an artefact of this pipeline")


@dataclass(frozen=True)
class McapSummary:
    """What ``outcome show`` prints about an MCAP file."""

    profile: str
    messages_per_topic: dict[str, int]
    schema_per_topic: dict[str, str]
    start_ns: int
    end_ns: int
    metadata_names: list[str]


def summarise_mcap(path: Path) -> McapSummary:
    """Message counts per topic, time range and metadata names (from the summary section)."""
    try:
        with open(path, "rb") as handle:
            reader = make_reader(handle)
            header = reader.get_header()
            summary = reader.get_summary()
            names = [m.name for m in reader.iter_metadata()]
    except (McapError, OSError) as error:
        raise SchemaError(f"{path}: not a readable MCAP file ({error})") from None
    if summary is None or summary.statistics is None:
        raise SchemaError(f"{path}: MCAP file has no summary section (was it written completely?)")
    stats = summary.statistics
    channels = summary.channels
    counts = {channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in channels.values()}
    return McapSummary(header.profile, counts, schemas, stats.message_start_time, stats.message_end_time, names)
