"""What travels to a campaign's workers besides the cases: each FMU once per worker, as bytes
(docs/campaigns.md, "On an existing Dask cluster"). Its own module because it imports
``distributed`` (half a second), which a plain ``orchestrator run`` never needs.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

from ..records.mcap_logger import sha256_file

FMU_FOLDER = "orchestrator-fmus"
local_fmus: dict[str, Path] = {}  # in a worker process: sha256 -> its copy, filled by FmuStore
unstored: dict[str, str] = {}     # in a worker process: sha256 -> why no copy could be written


class FmuStore(WorkerPlugin):
    """The campaign's FMUs as bytes (``{sha256: (file name, bytes)}``), unpacked by each worker
    into its own folder, ``<local directory>/orchestrator-fmus/<sha256>/<name>``, once: a worker
    that has the file already (a later campaign, a restarted process) keeps it, after checking
    that its content is the one its name promises (else it is written again, with one line). A
    local folder that cannot be written (read-only, full, a file in its place) gives way to the
    temporary folder; where neither can be, the cases of that worker fail naming why."""
    name = "orchestrator-fmus"

    def __init__(self, fmus: dict[str, tuple[str, bytes]]):
        self.fmus = fmus

    def setup(self, worker) -> None:
        bases = [Path(getattr(worker, "local_directory", None) or os.getcwd()) / FMU_FOLDER,
                 Path(tempfile.gettempdir()) / f"{FMU_FOLDER}-{os.getuid()}"]
        for sha, (name, data) in self.fmus.items():
            why = []
            for base in bases:
                target = base / sha / name
                try:
                    if target.is_file():
                        if sha256_file(target) == sha:
                            break
                        print(f"orchestrator: {target} is not the FMU its name promises (its sha256 differs): "
                              f"written again", file=sys.stderr)
                    target.parent.mkdir(parents=True, exist_ok=True)
                    staged = target.with_name(f".{name}.{os.getpid()}.tmp")
                    try:
                        staged.write_bytes(data)
                        os.replace(staged, target)  # a reader never sees half an FMU
                    finally:
                        staged.unlink(missing_ok=True)
                    break
                except OSError as err:
                    why.append(f"{base}: {err.strerror or err}")
            else:
                unstored[sha] = "; ".join(why)
                local_fmus.pop(sha, None)
                continue
            local_fmus[sha] = target
            unstored.pop(sha, None)
