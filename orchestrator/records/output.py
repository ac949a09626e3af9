"""Where a run's log may go, and how it gets there without harming anything.

- ``check_output`` refuses (each with the reason) a path that is a directory, an input of the run
  (the system file, an FMU, followed through symlinks), an existing file that is not an MCAP log,
  or a place that cannot be written; an existing MCAP log is replaced, which the CLI announces.
- ``LogTarget`` writes the log under a private name beside the target,
  ``<name>.<pid>.partial``, and moves it into place when it is finished; a lock file
  (``.<name>.lock``) refuses a second run to the same path while the first holds it. A run that
  is killed leaves its ``.partial`` file, which ``orchestrator recover`` turns into a finished log.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"


class OutputRefused(ValueError):
    """The output path cannot be used; the message says why and what would do."""


def is_mcap(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def check_output(path: Path, inputs=(), kind: str = "an MCAP log", magic: bytes | None = MCAP_MAGIC) -> Path:
    """The output path, or ``OutputRefused``. ``inputs``: files the run reads."""
    try:
        path = Path(path)
        str(path).encode()
        if "\x00" in str(path):
            raise OutputRefused(f"{path!r}: a path cannot hold a NUL character")
        if path.is_dir():
            raise OutputRefused(f"{path}: is a directory; give a file name, e.g. {path / 'run.mcap'}")
        target = path.resolve()
        for item in inputs:
            if Path(item).resolve() == target:
                raise OutputRefused(f"{path}: is an input of this run ({item}); give another output file")
        if target.exists():
            if not target.is_file():
                raise OutputRefused(f"{path}: exists and is not a regular file")
            if magic is not None and target.stat().st_size and not _starts_with(target, magic):
                raise OutputRefused(f"{path}: exists and is not {kind}; it is left alone: remove it or give "
                                    f"another output file")
        parent = target.parent
        parent.mkdir(parents=True, exist_ok=True)
        if not os.access(parent, os.W_OK):
            raise OutputRefused(f"{path}: the folder {parent} is not writable")
        return path
    except OutputRefused:
        raise
    except (OSError, ValueError) as err:
        raise OutputRefused(f"{str(path)[:200]}: cannot be written ({type(err).__name__}: {err})") from None


def _starts_with(path: Path, magic: bytes) -> bool:
    with open(path, "rb") as f:
        return f.read(len(magic)) == magic


class FileLock:
    """An exclusive flock on ``path`` (the file is made), refused at once with BlockingIOError
    while another process holds it; ``release`` removes the file while still holding it, so that
    no empty lock file stays behind. Used by the logs here and by a campaign's output folder."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._file = open(self.path, "a")  # OSError: a folder that cannot be written
        try:
            fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._file.close()
            raise

    def release(self) -> None:
        if not self._file.closed:
            try:
                os.unlink(self.path)
            except OSError:
                pass
            fcntl.flock(self._file, fcntl.LOCK_UN)
            self._file.close()


class LogTarget:
    """The private file a writer writes, the lock that keeps a second run away, the final move."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.partial = self.path.with_name(f"{self.path.name}.{os.getpid()}.partial")
        self.lock_path = self.path.with_name(f".{self.path.name}.lock")
        try:
            self._lock = FileLock(self.lock_path)
        except BlockingIOError:
            raise OutputRefused(f"{self.path}: another run is writing this log now; wait for it or give "
                                f"another output file") from None
        except OSError as err:  # a folder the log cannot be written in (/proc, read-only, gone)
            raise OutputRefused(f"{self.path}: cannot write the log there ({err.strerror or err})") from None

    def commit(self) -> None:
        """The finished log into place (atomic), then the lock released."""
        try:
            os.replace(self.partial, self.path)
        finally:
            self.release()

    def release(self) -> None:
        """The lock file removed while still held (no 0-byte file left beside the log), then released."""
        self._lock.release()
