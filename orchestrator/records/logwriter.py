"""The MCAP writer, in a process of its own: ``python -m orchestrator.records.logwriter`` reads frames on
its standard input and writes the log file.

Encoding JSON and writing MCAP cost more than stepping the FMUs; here they run on the other core,
off the master's loop, which only copies each step's raw values into a pipe. The writer ignores
SIGINT and SIGTERM: the master decides when the log ends, and the end of its input (the master
closed it, or the master died) finishes the file properly. Chunks are flushed to disk every
``flush_interval`` seconds, which bounds what is lost if both processes are killed at once.

Frames: one kind byte, a little-endian uint32 length, the payload.
  S  set-up (JSON): file, flush interval, channels with their variables and selection
  V  values: steps of (int64 log time, the run's Reals as doubles, its Integers and Booleans as
     int32); each channel says where its values start in either ("offsets")
  L  a /log record (JSON)      M  a metadata record (JSON)      A  an attachment (JSON)
"""
from __future__ import annotations

import json
import os
import signal
import struct
import sys
import time

import orjson

HEADER = struct.Struct("<cI")
_JSON_TYPES = {"Real": "number", "Integer": "integer", "Boolean": "boolean"}
FOXGLOVE_LOG_SCHEMA = {
    "title": "foxglove.Log", "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"}, "name": {"type": "string"},
        "file": {"type": "string"}, "line": {"type": "integer"},
    },
}


def frame(kind: bytes, payload: bytes) -> bytes:
    return HEADER.pack(kind, len(payload)) + payload


class ChannelEncoder:
    """JSON text of one component's variables (orjson: exact shortest floats, about five times
    faster than formatting them in Python, which made the writer slower than the master's loop;
    a non-finite value is written as null, as JSON has no NaN).

    ``variables`` are (name, type, unit, description, causality), Reals then Integers then
    Booleans, in the order their values arrive; ``selected`` the names to log (None: all).
    """

    def __init__(self, topic: str, variables: list[list], selected: list[str] | None):
        self.topic = topic
        keep = [i for i, v in enumerate(variables) if selected is None or v[0] in selected]
        self.keep = keep
        self.all = selected is None
        self.variables = [variables[i] for i in keep]
        self.names = [v[0] for v in self.variables]
        self.booleans = [v[0] for v in self.variables if v[1] == "Boolean"]  # arrive as int32 0/1
        self.counts = [sum(v[1] == t for v in variables) for t in ("Real", "Integer", "Boolean")]

    def encode(self, values: tuple) -> bytes:
        if not self.all:
            values = [values[i] for i in self.keep]
        message = dict(zip(self.names, values))
        for name in self.booleans:
            message[name] = message[name] != 0
        return orjson.dumps(message)

    def schema(self, title: str) -> bytes:
        props = {}
        for name, kind, unit, description, causality in self.variables:
            entry = {"type": _JSON_TYPES[kind], "description": description, "causality": causality}
            if unit:
                entry["unit"] = unit
            props[name] = entry
        return json.dumps({"title": title, "type": "object", "properties": props}).encode()


class LogFile:
    """The MCAP file and its channels, fed frame by frame."""

    def __init__(self, setup: dict):
        from mcap.writer import CompressionType, Writer

        self.file = open(setup["path"], "wb")
        self.writer = Writer(self.file, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library="auv-heading-cosim orchestrator")
        self.flush_interval = float(setup["flush_interval"])
        self._last_flush = time.monotonic()
        w = self.writer
        log_schema = w.register_schema("foxglove.Log", "jsonschema", json.dumps(FOXGLOVE_LOG_SCHEMA).encode())
        self.log_channel = w.register_channel("/log", "json", log_schema)
        n_real, n_int = setup["reals"], setup["integers"]
        self.step = struct.Struct(f"<q{n_real}d{n_int}i")
        # (channel id, encoder, its Reals' slice, its Integers' and Booleans' slice in a step's
        # record) of the channels that are logged
        self._logged = []
        for ch in setup["channels"]:
            enc = ChannelEncoder(ch["topic"], ch["variables"], ch["selected"])
            if not enc.variables:
                continue
            schema_id = w.register_schema(ch["schema"], "jsonschema", enc.schema(ch["title"]))
            channel_id = w.register_channel(ch["topic"], "json", schema_id, metadata=ch["metadata"])
            nr, ni, nb = enc.counts
            real, integer = 1 + ch["offsets"][0], 1 + n_real + ch["offsets"][1]
            self._logged.append((channel_id, enc, slice(real, real + nr), slice(integer, integer + ni + nb)))
        self.messages = 0
        self.busy = 0.0  # seconds spent encoding and writing messages
        self._sequence = 0

    def values(self, payload: bytes) -> None:
        start = time.perf_counter()
        add, logged = self.writer.add_message, self._logged
        count = 0
        for record in self.step.iter_unpack(payload):
            stamp = record[0]
            for channel_id, enc, reals, integers in logged:
                add(channel_id, stamp, enc.encode(record[reals] + record[integers]), stamp)
            count += 1
        self.messages += count * len(logged)
        now = time.monotonic()
        if now - self._last_flush >= self.flush_interval:
            self.flush()
            self._last_flush = now
        self.busy += time.perf_counter() - start

    def log(self, record: dict) -> None:
        self._sequence += 1
        stamp = record.pop("log_time")
        self.writer.add_message(self.log_channel, stamp, json.dumps(record).encode(), stamp, self._sequence)
        self.messages += 1

    def flush(self) -> None:
        self.writer.flush()
        os.fsync(self.file.fileno())

    def close(self) -> None:
        try:
            self.writer.finish()
        finally:
            self.file.close()


def read_exact(stream, n: int) -> bytes | None:
    data = b""
    while len(data) < n:
        chunk = stream.read(n - len(data))
        if not chunk:
            return None
        data += chunk
    return data


def main() -> int:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    stream = sys.stdin.buffer
    log = None
    try:
        while True:
            header = read_exact(stream, HEADER.size)
            if header is None:
                break  # the master closed its end, or died: finish the file
            kind, length = HEADER.unpack(header)
            payload = read_exact(stream, length)
            if payload is None:
                break
            if kind == b"V":
                log.values(payload)
            elif kind == b"S":
                log = LogFile(json.loads(payload))
            elif kind == b"L":
                log.log(json.loads(payload))
            elif kind == b"M":
                record = json.loads(payload)
                log.writer.add_metadata(record["name"], record["data"])
            elif kind == b"A":
                a = json.loads(payload)
                log.writer.add_attachment(create_time=a["log_time"], log_time=a["log_time"], name=a["name"],
                                          media_type=a["media_type"], data=a["data"].encode())
            else:
                raise ValueError(f"unknown frame kind {kind!r}")
    finally:
        if log is not None:
            log.close()
    import resource
    print(json.dumps({"messages": log.messages if log else 0, "busy_s": log.busy if log else 0.0,
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
