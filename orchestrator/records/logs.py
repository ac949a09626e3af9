"""Read run logs back: a summary (``info``), all messages of a channel as arrays (``read_channels``),
and ``recover``, which rebuilds a valid MCAP file from every complete chunk of a broken one."""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer


def info(path: Path) -> dict:
    """Channels with message counts, time range, metadata and attachments of a finished file."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        stats = summary.statistics
        channels = {c.id: c for c in summary.channels.values()}
        out = {
            "file": str(path),
            "messages": stats.message_count,
            "start_s": stats.message_start_time / 1e9,
            "end_s": stats.message_end_time / 1e9,
            "chunks": stats.chunk_count,
            "channels": {channels[cid].topic: n for cid, n in sorted(stats.channel_message_counts.items())},
            "metadata": {m.name: dict(m.metadata) for m in reader.iter_metadata()},
            "attachments": [a.name for a in reader.iter_attachments()],
        }
    return out


def read_channels(path: Path, topics: list[str] | None = None) -> dict[str, dict[str, list]]:
    """``{topic: {field: [values...], "t": [seconds...]}}`` for JSON channels (others are left
    out), CRCs checked. A
    field that a message lacks (another tool's messages may have optional keys) is None there:
    every list of a channel has one item per message."""
    data: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    counts: dict[str, int] = defaultdict(int)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
            if channel.message_encoding != "json":  # e.g. a pose in Foxglove's protobuf schemas
                continue
            row = json.loads(message.data)
            cols = data[channel.topic]
            n = counts[channel.topic]
            cols["t"].append(message.log_time / 1e9)
            for key, value in (row.items() if isinstance(row, dict) else ()):
                column = cols[key]
                if len(column) < n:
                    column.extend([None] * (n - len(column)))  # absent from the messages before
                column.append(value)
            counts[channel.topic] = n + 1
            for column in cols.values():
                if len(column) < n + 1:
                    column.append(None)  # absent from this message
    return {k: dict(v) for k, v in data.items()}


def metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f, validate_crcs=True).iter_metadata()}


def recover(broken: Path, fixed: Path) -> dict:
    """Copy every record of every complete chunk of ``broken`` into a new, finished ``fixed``.

    A file whose writer died before ``finish()`` has no footer and may end in a partial chunk;
    the records up to the last complete chunk are intact (each chunk carries its CRC).
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    metadata_records: list[Metadata] = []
    attachments: list[Attachment] = []
    stopped = ""
    with open(broken, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
                elif isinstance(record, Metadata):
                    metadata_records.append(record)
                elif isinstance(record, Attachment):
                    attachments.append(record)
        except Exception as err:  # the truncated or damaged tail
            stopped = f"{type(err).__name__}: {err}"
    with open(fixed, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="", library="orchestrator recover")
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in schemas.items()}
        channel_ids = {cid: w.register_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0),
                                               dict(c.metadata)) for cid, c in channels.items()}
        kept = 0
        for m in messages:
            if m.channel_id in channel_ids:
                w.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
                kept += 1
        for md in metadata_records:
            w.add_metadata(md.name, dict(md.metadata))
        for a in attachments:
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        w.add_metadata("recovered", {"from": str(broken), "messages": str(kept), "stopped_at": stopped})
        w.finish()
    last = max((m.log_time for m in messages), default=0) / 1e9
    return {"messages": kept, "channels": len(channel_ids), "last_time_s": last, "tail": stopped}
