"""Logs as tables: a ``time`` column and one column per signal (``component.variable``), written as
CSV or Parquet, the formats a spreadsheet, pandas or a plotting tool reads without this package.

The format follows the output's extension (``FORMATS``); MCAP stays the default and the only one
that keeps the run's metadata (versions, parameters, FMU hashes, the FMUs' log messages).

- ``TableWriter`` is the observer that writes a run's table when it finishes, after a fault too:
  what ran before the fault is in the file. It writes under a private name beside the target and
  moves the finished file into place (records/output.LogTarget); a killed run leaves no table, only
  the ``.partial`` (MCAP is the format that survives a hard kill: ``orchestrator recover``).
- ``write_table`` writes one (CSV with every float at full precision: Python's shortest repr,
  which reads back to the same double); ``read_mcap_table`` turns an MCAP log into the same columns
  (``orchestrator convert``).
"""
from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..master.observers import Observer, Recorder
from .output import MCAP_MAGIC, LogTarget, OutputRefused

# extension -> (what it is, for messages; the bytes an existing file of ours starts with)
FORMATS = {".mcap": ("an MCAP log", MCAP_MAGIC), ".csv": ("a CSV table of this tool", b"time,"),
           ".parquet": ("a Parquet file", b"PAR1")}


def output_format(path: Path) -> str:
    """The output's format, by its extension; ``OutputRefused`` naming the valid ones."""
    suffix = Path(path).suffix.lower()
    try:
        folder = Path(path).is_dir()
    except (OSError, ValueError):
        folder = False  # check_output says what is wrong with such a path
    if folder:
        raise OutputRefused(f"{path}: is a directory; give a file name, e.g. {Path(path) / 'run.mcap'}")
    if suffix not in FORMATS:
        raise OutputRefused(f"{path}: unknown output format {suffix or '(no extension)'!r}; valid extensions "
                            f"are {', '.join(FORMATS)} (MCAP keeps the run's metadata and log messages)")
    if suffix == ".parquet":
        from ..extras import MissingExtra, parquet
        try:
            parquet(f"{path}: a Parquet table")  # said before the run, not after it
        except MissingExtra as err:
            raise OutputRefused(f"{err}; or write .csv or .mcap") from None
    return suffix


def check_log_output(path: Path, inputs=()) -> Path:
    """``path`` if a log of its format may go there (output_format, then output.check_output with
    that format's kind and first bytes), else ``OutputRefused`` saying why."""
    from .output import check_output
    kind, magic = FORMATS[output_format(Path(path))]
    return check_output(Path(path), inputs, kind, magic)


def write_table(path: Path, time: np.ndarray, signals: dict[str, np.ndarray],
                units: dict[str, str | None] | None = None, target: LogTarget | None = None) -> Path:
    """``time`` and ``signals`` as CSV or Parquet (by ``path``'s extension), moved into place when whole."""
    import pandas as pd
    path = Path(path)
    fmt = output_format(path)
    if fmt == ".mcap":
        raise OutputRefused(f"{path}: a table is written as .csv or .parquet")
    target = target or LogTarget(path)
    frame = pd.DataFrame({"time": np.asarray(time, dtype=float),
                          **{name: np.asarray(v, dtype=float) for name, v in signals.items()}})
    try:
        if fmt == ".csv":
            # float_format=None: each float as repr(), the shortest text that reads back bit for bit
            frame.to_csv(target.partial, index=False, lineterminator="\n")
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq
            table = pa.Table.from_pandas(frame, preserve_index=False)
            fields = [f.with_metadata({"unit": (units or {}).get(f.name) or ""}) for f in table.schema]
            pq.write_table(table.cast(pa.schema(fields)), target.partial)
        target.commit()
    except BaseException:
        try:
            os.unlink(target.partial)
        except OSError:
            pass
        target.release()
        raise
    return path


class TableWriter(Observer):
    """The run's signals into a CSV or Parquet file at the end (``select`` and ``every`` as
    ``Recorder``'s). It keeps its own recorder, so that the caller's ``record`` is untouched."""

    def __init__(self, path: Path, select=None, every: int = 1):
        self.path = Path(path)
        output_format(self.path)
        self.target = LogTarget(self.path)  # refuses a second run to the same path
        self.recorder = Recorder(select, every)

    def signals(self):
        return self.recorder.signals()

    def started(self, run) -> None:
        self.recorder.started(run)

    def stepped(self, k: int, t: float) -> None:
        self.recorder.stepped(k, t)

    def finished(self, result) -> None:
        kept = SimpleNamespace()
        self.recorder.finished(kept)
        try:
            write_table(self.path, kept.time, kept.signals, kept.units, self.target)
        except OSError as err:
            result.fail(f"cannot write {self.path}: {err}")
            return
        result.output = self.path


def read_mcap_table(path: Path, signals: list[str] | None = None) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """An MCAP log's signals as (time, {component.variable: values}, units), in the log's order.
    ``signals`` picks some (``component.*``: all of one); an unknown one is a ``KeyError`` naming
    what the log holds."""
    import json
    from mcap.reader import make_reader
    from .logs import read_channels
    with open(path, "rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    schemas = {s.id: s for s in summary.schemas.values()}
    units, topics = {}, []
    for channel in sorted(summary.channels.values(), key=lambda c: c.id):
        # signals only: not the log's messages, the steering events, or an observer's messages
        # in another encoding (a pose in Foxglove's protobuf schemas)
        if channel.topic in ("/log", "/steering") or channel.schema_id not in schemas \
                or channel.message_encoding != "json":
            continue
        topics.append(channel.topic)
        props = json.loads(schemas[channel.schema_id].data or b"{}").get("properties", {})
        for name, prop in props.items():
            units[f"{channel.topic[1:]}.{name}"] = prop.get("unit") if isinstance(prop, dict) else None
    data = {topic: fields for topic, fields in read_channels(path, topics).items() if fields}
    times = {topic: np.asarray(fields.pop("t"), dtype=float) for topic, fields in data.items()}
    # One row per time any channel has. A log of ours has the same times on every channel; a
    # recovered one may end mid-step, another tool's may sample channels apart: a channel's
    # value at a time it has no message for is a missing value (NaN, an empty CSV cell).
    every = list(times.values())
    aligned = all(np.array_equal(t, every[0]) for t in every)
    time = np.empty(0) if not every else every[0] if aligned else np.unique(np.concatenate(every))
    columns = {}
    for topic, fields in data.items():
        rows = None if aligned else np.searchsorted(time, times[topic])
        for name, values in fields.items():
            try:
                column = np.asarray([np.nan if v is None else v for v in values], dtype=float)
            except (TypeError, ValueError):
                continue  # text or structures: no table column (convert keeps the numbers)
            if rows is not None:
                full = np.full(len(time), np.nan)
                full[rows] = column
                column = full
            columns[f"{topic[1:]}.{name}"] = column
    if signals:
        whole = {s[:-2] for s in signals if s.endswith(".*")}
        unknown = [s for s in signals if s not in columns and not (s.endswith(".*") and
                                                                    any(c.startswith(s[:-1]) for c in columns))]
        if unknown:
            raise KeyError(f"{', '.join(unknown)}: not in the log; it holds {', '.join(columns) or 'no signal'}")
        columns = {n: v for n, v in columns.items() if n in signals or n.split(".", 1)[0] in whole}
    return time, columns, {n: units.get(n) for n in columns}
