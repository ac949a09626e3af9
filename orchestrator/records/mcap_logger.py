"""The MCAP log, an observer of the run: every variable of every component at every step.

MCAP layout (opens in Foxglove or Lichtblick; plot by message path, e.g. ``/plant.psi``):
- one channel per component, ``/<component>``, JSON messages, a ``jsonschema`` schema giving each
  variable's type, unit, causality and description; ``log_time`` = simulated time in ns;
- ``/log``: FMU log messages and orchestrator warnings, in Foxglove's Log shape;
- metadata ``run`` (system file hash, algorithm, step, tool versions), ``fmu/<component>`` (GUID,
  sha256) and ``parameters/<component>`` (every parameter after initialization);
- the system file as an attachment.

The encoding and writing happen in a writer process (``logwriter.py``); the master's loop only
appends each step's raw values to a buffer that goes down a pipe every 64 KiB or 0.25 s. The
writer flushes a chunk to disk every ``flush_interval`` seconds (default 1 s): if the master dies,
the writer still finishes the file; if both die at once (a power cut), at most the last
``flush_interval + 0.25`` s of wall-clock time is lost, and ``orchestrator recover`` rebuilds a
valid file from the rest.
"""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .. import provenance
from ..errors import RunFailed
from ..master.observers import Observable, Observer
from ..status import Status
from .logwriter import _STAMP, DERIVED, frame
from .output import LogTarget

# FMI status -> Foxglove Log level (1 debug, 2 info, 3 warning, 4 error, 5 fatal)
LOG_LEVELS = {Status.OK: 2, Status.WARNING: 3, Status.DISCARD: 3, Status.ERROR: 4, Status.FATAL: 5,
              Status.PENDING: 2}
SEND_BYTES, SEND_SECONDS = 1 << 16, 0.25


def _widen(pipe) -> None:
    """A 1 MiB pipe where Linux allows it (64 KiB by default): the loop then never waits for the
    writer's moments of slowness (a chunk's compression, an fsync), only for a writer slower on
    average, which the end of the run waits for anyway."""
    try:
        import fcntl
        fcntl.fcntl(pipe.fileno(), getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
    except (ImportError, OSError, ValueError):
        pass  # not Linux, or above /proc/sys/fs/pipe-max-size: the default size works, slower


def ns(t: float) -> int:
    return int(round(t * 1e9))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class McapLogger(Observer):
    """The master's side of the log: starts the writer process and feeds it; every method is safe
    to call after a fault, and ``finished`` always is (it returns when the file is finished)."""

    def __init__(self, path: Path | None, flush_interval: float = 1.0, signals: list[str] | None = None,
                 every: int = 1, live: dict | None = None):
        """``path`` None: no file, the live server alone (``live``: its settings, records/live.py)."""
        self.path = Path(path) if path is not None else None
        self.every = every  # log every k-th step and the last (System.output_interval)
        self._last = 0
        self.target = LogTarget(self.path) if path is not None else None  # refuses a second run to the same path
        self.live = live
        # live: a step's values go out within 20 ms, not 0.25 s (the writer is on the other core)
        self.send_seconds = 0.02 if live else SEND_SECONDS
        self.commands = None  # what live clients asked for (a queue the steering manipulator reads)
        self.listening = None  # the live server's port, once it listens
        self.flush_interval = flush_interval
        self.signals_ = signals
        self._errors = tempfile.TemporaryFile()
        # Started now, so that its imports overlap the FMUs' instantiation.
        self.process = subprocess.Popen([sys.executable, "-m", "orchestrator.records.logwriter"], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=self._errors)
        self.pipe = self.process.stdin
        _widen(self.pipe)
        self.messages = 0
        self.channels_per_step = 0
        self._arrays: list = []
        self._buffer = bytearray()
        self._held = bytearray()  # whole frames waiting for the next write (values, observers' messages)
        self._last_send = time.monotonic()
        self._pending_logs: list[bytes] = []
        self._sequence = 0
        self.started_ = False
        self.closed = False
        self.writer_stopped = False
        self.writer_report: dict = {}
        self._derived = 0
        self._pending_channels: list[dict] = []
        self._report_lines: list[str] = []
        self._reader = None
        if live:
            import queue
            import threading
            self.commands = queue.SimpleQueue()
            self._listening = threading.Event()
            self._reader = threading.Thread(target=self._read_writer, name="live commands", daemon=True)
            self._reader.start()

    def _read_writer(self) -> None:
        """The writer's standard output: live clients' requests as they come, the report at the end."""
        for line in iter(self.process.stdout.readline, b""):
            try:
                message = json.loads(line)
            except ValueError:
                continue
            if "listening" in message:
                self.listening = message["listening"]
                self._listening.set()
            elif {"set", "playback", "refused"} & set(message):
                self.commands.put(message)
            else:
                self._report_lines.append(line.decode())
        self._listening.set()  # the writer ended: nobody waits for a server that is not coming

    def wait_listening(self, timeout: float = 30.0) -> int | None:
        """The live server's port, once it listens (None: the writer ended first)."""
        self._listening.wait(timeout)
        return self.listening

    def signals(self) -> set[str] | None:
        if not self.signals_:
            return None
        if any(s.endswith(".*") for s in self.signals_):  # a whole component: read it all
            return None
        return set(self.signals_)

    def _selected(self, component: str) -> list[str] | None:
        if not self.signals_:
            return None
        chosen = [s.split(".", 1)[1] for s in self.signals_ if s.split(".", 1)[0] == component]
        return None if "*" in chosen else chosen

    def _send(self, kind: bytes, payload: bytes) -> None:
        """One frame now, after whatever is held (the order of everything sent is kept)."""
        if self._buffer or self._held:
            self._send_values()
        self._send_frames(frame(kind, payload))

    def _partial(self) -> str:
        return str(self.target.partial) if self.target is not None else "(no file: live only)"

    def _send_json(self, kind: bytes, obj) -> None:
        self._send(kind, json.dumps(obj).encode())

    def _send_values(self) -> None:
        if self._buffer:
            self._held += frame(b"V", bytes(self._buffer))
            self._buffer.clear()
        if self._held:  # one write for the values and the messages held with them
            held, self._held = bytes(self._held), bytearray()
            self._send_frames(held)
        self._last_send = time.monotonic()

    def _send_frames(self, frames: bytes) -> None:
        if self.writer_stopped:
            return  # said once (the run ends on it); the messages of the fault path go nowhere
        try:
            self.pipe.write(frames)
        except (BrokenPipeError, ValueError, OSError):
            self.writer_stopped = True
            raise RunFailed(f"the log writer stopped: {self._writer_error()}; what it wrote is in "
                            f"{self._partial()} (python -m orchestrator recover {self._partial()} "
                            f"-o FIXED.mcap)") from None

    def _hold(self, kind: bytes, payload: bytes) -> None:
        """A frame after the values so far, sent with the next batch (the order kept, no write now)."""
        if self._buffer:
            self._held += frame(b"V", bytes(self._buffer))
            self._buffer.clear()
        self._held += frame(kind, payload)

    def _writer_error(self) -> str:
        self._errors.seek(0)
        text = self._errors.read().decode(errors="replace").strip()
        return text.splitlines()[-1] if text else f"exit code {self.process.poll()}"

    def started(self, run: Observable) -> None:
        system = run.system
        channels = []
        for name, view in run.components.items():
            variables = [[v.name, v.type, v.unit, v.description, v.causality] for v in view.variables]
            selected = self._selected(name)
            if selected is None or selected:
                self.channels_per_step += 1
            channels.append({"topic": f"/{name}", "title": name, "schema": f"cosim.{name}", "variables": variables,
                             "selected": selected, "offsets": [view.offsets[0], view.offsets[1]],
                             "metadata": {"fmu": str(view.fmu_path), "guid": view.model_description.guid}})
        # a step is the run's two value blocks, whole (Observable.blocks): two appends, not one per array
        blocks = run.blocks
        n_real, n_int = blocks.n_reals, blocks.n_integers
        self._arrays = [memoryview(block).cast("B") for block in blocks.numpy() if len(block)]
        self._last = run.steps
        live = None
        if self.live:
            live = {**self.live, "name": system.name, "start_ns": ns(system.start), "stop_ns": ns(system.stop)}
        self._send_json(b"S", {"path": str(self.target.partial) if self.target is not None else None,
                               "flush_interval": self.flush_interval, "reals": n_real, "integers": n_int,
                               "channels": channels, "live": live})
        self.started_ = True
        for spec in self._pending_channels:
            self._send_json(b"C", spec)
        self._pending_channels.clear()
        if self.live:
            port = self.wait_listening()
            if port is None:
                raise RunFailed(f"the live server did not start: {self._writer_error()}")
            print(f"live: ws://{self.live['host']}:{port} (in Foxglove: Open connection, Foxglove WebSocket)",
                  file=sys.stderr, flush=True)
        self._metadata("run", {
            "system": str(system.path), "system_sha256": system.sha256, "name": system.name,
            "algorithm": run.algorithm, "order": ",".join(run.order),
            "start": repr(system.start), "stop": repr(system.stop), "step": repr(system.step),
            "overrides": json.dumps(system.overrides, sort_keys=True, default=str),
            **{f"version.{k}": v for k, v in provenance.tool_versions().items()},
        })
        for name, view in run.components.items():
            md = view.model_description
            self._metadata(f"fmu/{name}", {"path": str(view.fmu_path), "guid": md.guid,
                                          "sha256": sha256_file(view.fmu_path), "modelName": md.modelName,
                                          "generationTool": md.generationTool or "", "version": md.version or ""})
        if system.source_text:
            self._send_json(b"A", {"name": system.path.name, "media_type": "application/json",
                                   "log_time": ns(system.start), "data": system.source_text})
        for payload in self._pending_logs:
            self._send(b"L", payload)
        self._pending_logs.clear()

    def initialized(self, run: Observable) -> None:
        for name, view in run.components.items():
            self._metadata(f"parameters/{name}", view.parameters())

    def _metadata(self, name: str, data: dict[str, str]) -> None:
        self._send_json(b"M", {"name": name, "data": data})

    def stepped(self, k: int, t: float) -> None:
        if k % self.every and k != self._last:
            return
        buf = self._buffer
        buf += _STAMP.pack(ns(t))
        for values in self._arrays:
            buf += values
        self.messages += self.channels_per_step
        if len(buf) + len(self._held) >= SEND_BYTES or time.monotonic() - self._last_send >= self.send_seconds:
            self._send_values()

    # --- an observer's own channels (e.g. a vehicle's pose) and steering events -----------------
    def add_channel(self, topic: str, message_encoding: str, schema_name: str, schema_encoding: str,
                    schema: bytes) -> int:
        """A channel of another observer's messages, in the file and the live stream; its index."""
        import base64
        spec = {"topic": topic, "message_encoding": message_encoding, "schema_name": schema_name,
                "schema_encoding": schema_encoding, "schema": base64.b64encode(schema).decode()}
        if self.started_:
            self._send_json(b"C", spec)
        else:  # (observers add theirs before the run: sent after the set-up)
            self._pending_channels.append(spec)
        self._derived += 1
        return self._derived - 1

    def publish(self, channel: int, t: float, data: bytes) -> None:
        if self.closed:
            return
        self._hold(b"D", DERIVED.pack(channel, ns(t)) + data)  # in time order with the values
        self.messages += 1

    def steered(self, target: str, value: float, t: float, source: str, causality: str) -> None:
        """A change applied from ``t`` on: on /steering, so that the run can be replayed."""
        if self.closed:
            return
        self._send_values()
        self._send_json(b"E", {"target": target, "value": value, "causality": causality, "source": source,
                               "log_time": ns(t)})
        self.messages += 1

    def logged(self, component: str, status: int, message: str, t: float) -> None:
        if self.closed:
            return
        stamp = ns(t)
        self._sequence += 1
        record = json.dumps({"timestamp": {"sec": stamp // 1_000_000_000, "nsec": stamp % 1_000_000_000},
                             "level": LOG_LEVELS.get(status, 2), "message": message, "name": component,
                             "file": "", "line": 0, "log_time": stamp}).encode()
        self.messages += 1
        if not self.started_:
            self._pending_logs.append(record)
            return
        self._send_values()  # keep the order of values and messages
        self._send(b"L", record)

    def finished(self, result) -> None:
        """Finish the file; a writer that failed fails the run (its log is not whole)."""
        try:
            self.close()
        finally:
            if self.target is not None:  # (the live stream alone is not the run's output)
                result.messages = self.messages
                result.output = self.path

    def close(self) -> None:
        """Send what is left, end the writer's input, wait until the file is finished."""
        if self.closed:
            return
        self.closed = True
        try:
            if self.started_:
                self._send_values()
            else:  # the run failed before it started (e.g. at instantiation): a log of its messages
                self._send_json(b"S", {"path": str(self.target.partial) if self.target is not None else None,
                                       "flush_interval": self.flush_interval, "reals": 0, "integers": 0,
                                       "channels": []})
                self.started_ = True
                for payload in self._pending_logs:
                    self._send(b"L", payload)
                self._pending_logs.clear()
            self.pipe.close()
        except (BrokenPipeError, RunFailed, ValueError):
            pass
        if self._reader is not None:
            self._reader.join(timeout=600)
            out = "".join(self._report_lines)
        else:
            out = self.process.stdout.read().decode()
        self.process.stdout.close()
        self.process.wait(timeout=600)
        if self.process.returncode != 0:
            if self.target is not None:
                self.target.release()
            kept = (f"; what was written is in {self.target.partial} (python -m orchestrator recover "
                    f"{self.target.partial} -o FIXED.mcap)" if self.target is not None
                    and self.target.partial.exists() else "")
            raise RunFailed(f"the log writer failed: {self._writer_error()}{kept}")
        if self.target is not None:
            try:
                self.target.commit()
            except OSError as err:
                raise RunFailed(f"cannot move the finished log {self.target.partial} to {self.path}: {err}") from None
        self.writer_report = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
        written = self.writer_report.get("messages", 0)
        if self.started_ and written != self.messages:
            raise RunFailed(f"the log writer wrote {written} messages of {self.messages}")
