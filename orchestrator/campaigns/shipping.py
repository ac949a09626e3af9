"""What travels to a campaign's workers besides the cases: each FMU once per worker, as bytes
(docs/campaigns.md, "On an existing Dask cluster"). Its own module because it imports
``distributed`` (half a second), which a plain ``orchestrator run`` never needs.
"""
from __future__ import annotations

import os
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

FMU_FOLDER = "orchestrator-fmus"
local_fmus: dict[str, Path] = {}  # in a worker process: sha256 -> its copy, filled by FmuStore


class FmuStore(WorkerPlugin):
    """The campaign's FMUs as bytes (``{sha256: (file name, bytes)}``), unpacked by each worker
    into its own folder, ``<local directory>/orchestrator-fmus/<sha256>/<name>``, once: a worker
    that has the file already (a later campaign, a restarted process) keeps it."""
    name = "orchestrator-fmus"

    def __init__(self, fmus: dict[str, tuple[str, bytes]]):
        self.fmus = fmus

    def setup(self, worker) -> None:
        base = Path(getattr(worker, "local_directory", None) or os.getcwd()) / FMU_FOLDER
        for sha, (name, data) in self.fmus.items():
            target = base / sha / name
            if not target.is_file():
                target.parent.mkdir(parents=True, exist_ok=True)
                staged = target.with_name(f".{name}.{os.getpid()}.tmp")
                staged.write_bytes(data)
                os.replace(staged, target)  # a reader never sees half an FMU
            local_fmus[sha] = target
