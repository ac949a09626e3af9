"""A campaign's folder: what it holds (its own entries, ``OWN``), its record (campaign.json), the
rows as Parquet parts written while it runs and folded into results.parquet at its end, the logs
the workers send back, and the lock that keeps a second campaign out (docs/campaigns.md, "What a
campaign directory holds"). Used by the client (runner.py) and by ``status``/``report``; a worker
touches none of it.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

FLUSH_ROWS, FLUSH_SECONDS = 16, 2.0
RESULTS, PARTS, CAMPAIGN_JSON, LOGS = "results.parquet", "parts", "campaign.json", "logs"
SUPERSEDED = "superseded.parquet"
REPORT, FIGURES = "report.md", "figures"
OWN = (RESULTS, PARTS, CAMPAIGN_JSON, LOGS, SUPERSEDED, REPORT, FIGURES)  # what a campaign folder holds
STATUSES = ("ok", "fault", "timeout", "crashed")


class CampaignError(Exception):
    """The campaign cannot start (exit 2): the message says why and what to do."""


def campaign_file_at(out_dir: Path, path: Path) -> str | None:
    """Which of the campaign folder's own files or folders ``path`` is or lies in, or None."""
    try:
        inside = Path(path).resolve().relative_to(Path(out_dir).resolve())
    except (ValueError, OSError):
        return None
    return inside.parts[0] if inside.parts and inside.parts[0] in OWN else None


def _all_rows(out_dir: Path):
    """Every row written so far (results.parquet and the parts), the last one of each case kept."""
    import pandas as pd
    files = []
    if (out_dir / RESULTS).is_file():
        files.append(out_dir / RESULTS)
    files += sorted((out_dir / PARTS).glob("*.parquet")) if (out_dir / PARTS).is_dir() else []
    frames = []
    for f in files:
        try:
            frames.append(pd.read_parquet(f))
        except Exception as err:  # ArrowInvalid, OSError: a truncated or foreign file
            raise CampaignError(f"{f}: cannot read the rows ({type(err).__name__}: {str(err)[:120]}); move the "
                                f"file away to run its cases again with --resume") from None
    frames = [f for f in frames if len(f)]
    if frames and any("case" not in f or "finished" not in f for f in frames):
        raise CampaignError(f"{out_dir}: a Parquet file there holds no campaign rows (no 'case' column); "
                            f"give a folder of its own as -o")
    if not frames:
        return pd.DataFrame()
    rows = pd.concat(frames, ignore_index=True)
    rows = rows.sort_values(["finished"], kind="stable").drop_duplicates("case", keep="last")
    return rows.sort_values("index").reset_index(drop=True)


def read_record(out_dir: Path) -> dict:
    """DIR/campaign.json, the run's record; CampaignError naming the file if it is not one."""
    path = Path(out_dir) / CAMPAIGN_JSON
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as err:
        raise CampaignError(f"{path}: cannot read the campaign record ({type(err).__name__}: {str(err)[:120]})") from None
    if not isinstance(record, dict) or not isinstance(record.get("case_keys"), list) or "campaign" not in record:
        raise CampaignError(f"{path}: not a campaign run's record (no case_keys): a campaign file, or a file of "
                            f"another tool; give a folder of its own as -o")
    return record


def _current(out_dir: Path, rows):
    """Which rows belong to the campaign's current cases (campaign.json's keys): a case whose file,
    FMUs or parameters changed has a new key, and its earlier row is superseded."""
    try:
        keys = set(read_record(out_dir)["case_keys"])
    except FileNotFoundError:
        return np.ones(len(rows), dtype=bool)
    return rows["case"].isin(keys).to_numpy() if len(rows) else np.ones(0, dtype=bool)


def read_rows(out_dir: Path | str):
    """The rows of the campaign's current cases, the last one of each (results.parquet and the parts)."""
    out_dir = Path(out_dir)
    rows = _all_rows(out_dir)
    return rows[_current(out_dir, rows)].reset_index(drop=True) if len(rows) else rows


class _Writer:
    """Rows to Parquet parts, each written whole under a temporary name and then renamed."""

    def __init__(self, out_dir: Path, run: int):
        self.parts = out_dir / PARTS
        self.parts.mkdir(parents=True, exist_ok=True)
        self.run, self.sequence, self.pending, self.last = run, 0, [], time.monotonic()

    def add(self, row: dict) -> None:
        self.pending.append(row)
        if len(self.pending) >= FLUSH_ROWS or time.monotonic() - self.last >= FLUSH_SECONDS:
            self.flush()

    def flush(self) -> None:
        self.last = time.monotonic()
        if not self.pending:
            return
        import pandas as pd
        frame = pd.DataFrame(self.pending)
        self.sequence += 1
        final = self.parts / f"run{self.run:03d}-{self.sequence:06d}.parquet"
        staged = final.with_suffix(".tmp")
        try:
            frame.to_parquet(staged, index=False)
            os.replace(staged, final)
        except OSError as err:  # a full disk, a folder gone: the rows written so far stay
            try:
                staged.unlink()
            except OSError:
                pass
            raise CampaignError(f"{self.parts}: cannot write the rows ({err.strerror or err}); the rows written "
                                f"before are kept: run again with --resume when it can be written") from None
        self.pending = []


def fold(out_dir: Path) -> int:
    """Fold the parts into results.parquet (atomically) and remove them; rows of earlier versions of
    changed cases go to superseded.parquet. Returns the current rows."""
    import pandas as pd
    rows = _all_rows(out_dir)
    current = _current(out_dir, rows)
    if len(rows) and not current.all():
        old = out_dir / SUPERSEDED
        stale = pd.concat([pd.read_parquet(old), rows[~current]] if old.is_file() else [rows[~current]],
                          ignore_index=True).drop_duplicates("case", keep="last")
        stale.to_parquet(out_dir / (SUPERSEDED + ".tmp"), index=False)
        os.replace(out_dir / (SUPERSEDED + ".tmp"), old)
    rows = rows[current]
    if len(rows):
        staged = out_dir / (RESULTS + ".tmp")
        rows.to_parquet(staged, index=False)
        os.replace(staged, out_dir / RESULTS)
    for part in sorted((out_dir / PARTS).glob("*.parquet")) if (out_dir / PARTS).is_dir() else []:
        part.unlink()
    return len(rows)


class _OutputLock:
    """One campaign run per output folder at a time: an flock on DIR/.campaign.lock, removed at the end."""

    def __init__(self, out_dir: Path):
        self.path = out_dir / ".campaign.lock"

    def __enter__(self):
        from ..records.output import FileLock
        try:
            self.lock = FileLock(self.path)
        except BlockingIOError:
            raise CampaignError(f"{self.path.parent}: another campaign run is writing this folder; wait for it "
                                f"or give another -o") from None
        except OSError as err:
            raise CampaignError(f"{self.path}: cannot lock the results folder ({err.strerror or err})") from None
        return self

    def __exit__(self, *exc):
        self.lock.release()
        return False


def _land_log(row: dict, out_dir: Path) -> dict:
    """A case's log, sent back as bytes, into the client's DIR/logs (its name in the row)."""
    data = row.pop("log_bytes", None)
    if data is not None and row.get("log"):
        path = out_dir / LOGS / row["log"]
        staged = path.with_name(f".{path.name}.tmp")
        staged.write_bytes(data)
        os.replace(staged, path)
        row["log"] = str(path.resolve())
    return row
