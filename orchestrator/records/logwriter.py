"""The MCAP writer, in a process of its own: ``python -m orchestrator.records.logwriter`` reads frames on
its standard input and writes the log file.

Encoding JSON and writing MCAP cost more than stepping the FMUs; here they run on the other core,
off the master's loop, which only copies each step's raw values into a pipe. The writer ignores
SIGINT and SIGTERM: the master decides when the log ends, and the end of its input (the master
closed it, or the master died) finishes the file properly. Chunks are flushed to disk every
``flush_interval`` seconds, which bounds what is lost if both processes are killed at once.

Frames: one kind byte, a little-endian uint32 length, the payload.
  S  set-up (JSON): file (or none: live only), flush interval, channels with their variables and
     selection, the live server's settings (or none)
  V  values: steps of (int64 log time, the run's Reals as doubles, its Integers and Booleans as
     int32); each channel says where its values start in either ("offsets")
  L  a /log record (JSON)      M  a metadata record (JSON)      A  an attachment (JSON)
  C  an observer's channel (JSON: topic, encodings, schema as base64)
  D  an observer's message: uint16 channel index (in C order), int64 log time, the encoded bytes
  E  a steering event (JSON: target, value, log_time) on /steering

Each message is encoded once and given to every sink: the MCAP file and, with ``live``, the
Foxglove WebSocket server (records/live.py).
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
DERIVED = struct.Struct("<Hq")  # a D frame's channel index and log time
_STAMP = struct.Struct("<q")     # a V frame's step starts with its log time
STEERING_SCHEMA = {
    "title": "orchestrator.Steering", "type": "object",
    "properties": {
        "target": {"type": "string", "description": "component.variable that was changed"},
        "value": {"type": "number", "description": "its value from this time on"},
        "causality": {"type": "string", "description": "input (fixed from then on) or parameter (tunable)"},
        "source": {"type": "string", "description": "who changed it (live: a WebSocket client)"},
    },
}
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
        self.live = None
        if setup.get("live"):
            from .live import LiveSink
            self.live = LiveSink(setup["live"])
        self.file = self.writer = None
        if setup.get("path"):
            from mcap.writer import CompressionType, Writer
            self.file = open(setup["path"], "wb")
            self.writer = Writer(self.file, compression=CompressionType.ZSTD)
            self.writer.start(profile="", library="orchestrator")
        self.flush_interval = float(setup["flush_interval"])
        self._last_flush = time.monotonic()
        self.log_channel = self._channel("/log", "json", "foxglove.Log", "jsonschema",
                                         json.dumps(FOXGLOVE_LOG_SCHEMA).encode())
        self.steering_channel = None
        self._derived: list[tuple[int, str]] = []  # (MCAP channel id, topic) of the C frames
        n_real, n_int = setup["reals"], setup["integers"]
        self.step = struct.Struct(f"<q{n_real}d{n_int}i")
        # (channel id, encoder, its Reals' slice, its Integers' and Booleans' slice in a step's
        # record) of the channels that are logged
        self._logged = []
        for ch in setup["channels"]:
            enc = ChannelEncoder(ch["topic"], ch["variables"], ch["selected"])
            if not enc.variables:
                continue
            channel_id = self._channel(ch["topic"], "json", ch["schema"], "jsonschema", enc.schema(ch["title"]),
                                       ch["metadata"])
            nr, ni, nb = enc.counts
            real, integer = 1 + ch["offsets"][0], 1 + n_real + ch["offsets"][1]
            self._logged.append((channel_id, ch["topic"], enc, slice(real, real + nr),
                                 slice(integer, integer + ni + nb)))
        self.messages = 0
        self.busy = 0.0  # seconds spent encoding and writing messages
        self._sequence = 0

    def _channel(self, topic, encoding, schema_name, schema_encoding, schema: bytes, metadata=None) -> int:
        """The channel in every sink; its MCAP id (-1 without a file)."""
        if self.live is not None:
            self.live.channel(topic, encoding, schema_name, schema_encoding, schema, metadata)
        if self.writer is None:
            return -1
        schema_id = self.writer.register_schema(schema_name, schema_encoding, schema)
        return self.writer.register_channel(topic, encoding, schema_id, metadata=metadata or {})

    def _add(self, channel_id: int, topic: str, stamp: int, data: bytes, sequence: int = 0) -> None:
        if self.writer is not None:
            self.writer.add_message(channel_id, stamp, data, stamp, sequence)
        if self.live is not None:
            self.live.log(topic, data, stamp)

    def values(self, payload: bytes) -> None:
        start = time.perf_counter()
        logged = self._logged
        count, stamp = 0, None
        if self.live is None or not self.live.subscriptions:  # the file alone: the hot path of every run
            if self.writer is not None:
                add = self.writer.add_message
                for record in self.step.iter_unpack(payload):
                    stamp = record[0]
                    for channel_id, _, enc, reals, integers in logged:
                        add(channel_id, stamp, enc.encode(record[reals] + record[integers]), stamp)
                    count += 1
            elif payload:  # live alone, nobody subscribed: nothing to encode, only the time to tell
                count = len(payload) // self.step.size
                stamp = _STAMP.unpack_from(payload, (count - 1) * self.step.size)[0]
            if self.live is not None and stamp is not None:
                self.live.time(stamp)
        else:
            add = self._add
            for record in self.step.iter_unpack(payload):
                stamp = record[0]
                for channel_id, topic, enc, reals, integers in logged:
                    add(channel_id, topic, stamp, enc.encode(record[reals] + record[integers]))
                count += 1
            if stamp is not None:
                self.live.time(stamp)
        self.messages += count * len(logged)
        now = time.monotonic()
        if self.writer is not None and now - self._last_flush >= self.flush_interval:
            self.flush()
            self._last_flush = now
        self.busy += time.perf_counter() - start

    def log(self, record: dict) -> None:
        self._sequence += 1
        stamp = record.pop("log_time")
        self._add(self.log_channel, "/log", stamp, json.dumps(record).encode(), self._sequence)
        self.messages += 1

    def derived_channel(self, spec: dict) -> None:
        import base64
        topic = spec["topic"]
        channel_id = self._channel(topic, spec["message_encoding"], spec["schema_name"], spec["schema_encoding"],
                                   base64.b64decode(spec["schema"]), spec.get("metadata"))
        self._derived.append((channel_id, topic))

    def derived(self, payload: bytes) -> None:
        index, stamp = DERIVED.unpack_from(payload)
        channel_id, topic = self._derived[index]
        self._add(channel_id, topic, stamp, payload[DERIVED.size:])
        self.messages += 1

    def steered(self, event: dict) -> None:
        if self.steering_channel is None:
            self.steering_channel = self._channel("/steering", "json", "orchestrator.Steering", "jsonschema",
                                                  json.dumps(STEERING_SCHEMA).encode())
        stamp = event.pop("log_time")
        self._add(self.steering_channel, "/steering", stamp, json.dumps(event).encode())
        self.messages += 1
        if self.live is not None:
            self.live.steered(event["target"], event["value"])

    def flush(self) -> None:
        self.writer.flush()
        os.fsync(self.file.fileno())

    def close(self) -> None:
        try:
            if self.live is not None:
                self.live.close()
        finally:
            if self.writer is not None:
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
                try:
                    log = LogFile(json.loads(payload))
                except Exception as err:  # e.g. the live server's port taken since the master checked it
                    print(f"cannot start the log: {type(err).__name__}: {err}", file=sys.stderr)
                    return 1
            elif kind == b"L":
                log.log(json.loads(payload))
            elif kind == b"D":
                log.derived(payload)
            elif kind == b"C":
                log.derived_channel(json.loads(payload))
            elif kind == b"E":
                log.steered(json.loads(payload))
            elif kind == b"M":
                record = json.loads(payload)
                if log.writer is not None:
                    log.writer.add_metadata(record["name"], record["data"])
            elif kind == b"A":
                a = json.loads(payload)
                if log.writer is not None:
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
