"""Who records: the MCAP log of every variable at every step, and the progress bar.

MCAP layout (opens in Foxglove or Lichtblick; plot by message path, e.g. ``/plant.psi``):
- one channel per component, ``/<component>``, JSON messages, a ``jsonschema`` schema giving each
  variable's type, unit, causality and description; ``log_time`` = simulated time in ns;
- ``/log``: FMU log messages and orchestrator warnings, in Foxglove's Log shape;
- metadata ``run`` (system file hash, algorithm, step, tool versions), ``fmu/<component>`` (GUID,
  sha256) and ``parameters/<component>`` (every parameter after initialization);
- the system file as an attachment.

Chunks are flushed to disk every ``flush_interval`` seconds of wall-clock time (default 1 s), so a
run killed hard loses at most that much; ``orchestrator recover`` rebuilds such a file.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

from mcap.writer import CompressionType, Writer

from .slave import Slave

LOG_LEVELS = {0: 2, 1: 3, 2: 3, 3: 4, 4: 5, 5: 2}  # FMI status -> Foxglove Log level
FOXGLOVE_LOG_SCHEMA = {
    "title": "foxglove.Log", "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"}, "name": {"type": "string"},
        "file": {"type": "string"}, "line": {"type": "integer"},
    },
}
_JSON_TYPES = {"Real": "number", "Integer": "integer", "Boolean": "boolean"}
_BOOL = ("false", "true")


def ns(t: float) -> int:
    return int(round(t * 1e9))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def tool_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version
    out = {"python": sys.version.split()[0]}
    for pkg in ("auv-heading-cosim", "fmpy", "pythonfmu", "mcap", "numpy", "scipy", "piqp"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


class Encoder:
    """The JSON text of one component's logged variables, by a format string made once."""

    def __init__(self, slave: Slave, selected: set[str] | None):
        self.slave = slave
        keep = (lambda v: True) if selected is None else (lambda v: v.name in selected)
        self.reals = [i for i, v in enumerate(slave.logged["Real"]) if keep(v)]
        self.ints = [i for i, v in enumerate(slave.logged["Integer"]) if keep(v)]
        self.bools = [i for i, v in enumerate(slave.logged["Boolean"]) if keep(v)]
        lg = slave.logged
        parts = ([f'"{lg["Real"][i].name}":%r' for i in self.reals]
                 + [f'"{lg["Integer"][i].name}":%d' for i in self.ints]
                 + [f'"{lg["Boolean"][i].name}":%s' for i in self.bools])
        self.template = "{" + ",".join(parts) + "}"
        self.everything = selected is None
        self.variables = ([lg["Real"][i] for i in self.reals] + [lg["Integer"][i] for i in self.ints]
                          + [lg["Boolean"][i] for i in self.bools])

    def encode(self) -> bytes:
        s = self.slave
        if self.everything:
            values = (*s.real_values, *s.int_values, *[_BOOL[b != 0] for b in s.bool_values])
        else:
            rv, iv, bv = s.real_values, s.int_values, s.bool_values
            values = (*[rv[i] for i in self.reals], *[iv[i] for i in self.ints],
                      *[_BOOL[bv[i] != 0] for i in self.bools])
        text = self.template % values
        if ":nan" in text or ":inf" in text or ":-inf" in text:  # not JSON: null them
            text = json.dumps({v.name: (x if not isinstance(x, float) or math.isfinite(x) else None)
                               for v, x in zip(self.variables, values)})
        return text.encode()

    def schema(self) -> bytes:
        props = {}
        for v in self.variables:
            entry = {"type": _JSON_TYPES[v.type], "description": v.description, "causality": v.causality}
            if v.unit:
                entry["unit"] = v.unit
            props[v.name] = entry
        return json.dumps({"title": self.slave.name, "type": "object", "properties": props}).encode()


class McapLogger:
    """Writes the MCAP log; every method is safe to call after a fault, and ``close`` always is."""

    def __init__(self, path: Path, flush_interval: float = 1.0, signals: list[str] | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.file = open(self.path, "wb")
        self.writer = Writer(self.file, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library="auv-heading-cosim orchestrator")
        self.flush_interval = flush_interval
        self.signals = signals
        self.channels: list[tuple[int, Encoder]] = []
        self.log_channel = None
        self.messages = 0
        self._last_flush = time.monotonic()
        self._sequence = 0
        self.closed = False

    def _selected(self, component: str) -> set[str] | None:
        if not self.signals:
            return None
        chosen = [s.split(".", 1)[1] for s in self.signals if s.split(".", 1)[0] == component]
        if "*" in chosen:
            return None
        return set(chosen)

    def started(self, execution) -> None:
        system = execution.system
        w = self.writer
        log_schema = w.register_schema("foxglove.Log", "jsonschema", json.dumps(FOXGLOVE_LOG_SCHEMA).encode())
        self.log_channel = w.register_channel("/log", "json", log_schema)
        for name, slave in execution.slaves.items():
            selected = self._selected(name)
            if selected is not None and not selected:
                continue
            enc = Encoder(slave, selected)
            schema_id = w.register_schema(f"auv.{name}", "jsonschema", enc.schema())
            channel = w.register_channel(f"/{name}", "json", schema_id,
                                         metadata={"fmu": str(slave.fmu_path), "guid": slave.md.guid})
            self.channels.append((channel, enc))
        w.add_metadata("run", {
            "system": str(system.path), "system_sha256": system.sha256, "name": system.name,
            "algorithm": execution.algorithm.name, "order": ",".join(n for n, _ in execution.algorithm.sequence),
            "start": repr(system.start), "stop": repr(system.stop), "step": repr(system.step),
            "overrides": json.dumps(execution.overrides, sort_keys=True),
            **{f"version.{k}": v for k, v in tool_versions().items()},
        })
        for name, slave in execution.slaves.items():
            md = slave.md
            w.add_metadata(f"fmu/{name}", {"path": str(slave.fmu_path), "guid": md.guid,
                                          "sha256": sha256_file(slave.fmu_path), "modelName": md.modelName,
                                          "generationTool": md.generationTool or "",
                                          "version": md.version or ""})
        if system.source_text:
            w.add_attachment(create_time=ns(system.start), log_time=ns(system.start), name=system.path.name,
                             media_type="application/json", data=system.source_text.encode())

    def parameters(self, name: str, values: dict[str, str]) -> None:
        self.writer.add_metadata(f"parameters/{name}", values)

    def stepped(self, t: float) -> None:
        stamp = ns(t)
        add = self.writer.add_message
        for channel, enc in self.channels:
            add(channel, stamp, enc.encode(), stamp)
        self.messages += len(self.channels)
        now = time.monotonic()
        if now - self._last_flush >= self.flush_interval:
            self.flush()
            self._last_flush = now

    def log(self, component: str, status: int, message: str, t: float) -> None:
        if self.closed or self.log_channel is None:
            return
        stamp = ns(t)
        record = {"timestamp": {"sec": stamp // 1_000_000_000, "nsec": stamp % 1_000_000_000},
                  "level": LOG_LEVELS.get(status, 2), "message": message, "name": component,
                  "file": "", "line": 0}
        self._sequence += 1
        self.writer.add_message(self.log_channel, stamp, json.dumps(record).encode(), stamp, self._sequence)
        self.messages += 1

    def flush(self) -> None:
        self.writer.flush()
        os.fsync(self.file.fileno())

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self.writer.finish()
        finally:
            self.file.close()


class Progress:
    """A progress bar on a terminal (tqdm, stderr); nothing otherwise."""

    def __init__(self, total: int, label: str, enabled: bool | None = None):
        enabled = sys.stderr.isatty() if enabled is None else enabled
        self.bar = None
        if enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=total, desc=label, unit="step", mininterval=0.2, leave=False)
        self.every = max(1, total // 200)

    def stepped(self, k: int) -> None:
        if self.bar is not None and k % self.every == 0:
            self.bar.n = k
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
