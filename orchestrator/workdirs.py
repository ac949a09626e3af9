"""The temporary folders in which processes unpack FMUs (master/slave.py ``unpacked``), and their
removal when a process ended without running its exit handlers: killed, a stopped worker, a
multiprocessing pool's worker (terminated at the end of a ``with``, or leaving through os._exit).

Each folder has an ``.owner`` file that its process keeps locked while it lives; the system drops
the lock when the process ends, however it ends. Any process that imports the orchestrator
removes, when it starts unpacking and when it exits, every such folder whose lock it can take:
stdlib only, so that the log writer and every worker can do it at no cost.
"""
from __future__ import annotations

import fcntl
import shutil
import tempfile
from pathlib import Path

WORKDIR_PREFIX = "orchestrator_fmus_"


def hold(folder: str):
    """``folder``'s .owner, open and locked: this process owns the folder while the file is open."""
    f = open(Path(folder) / ".owner", "w")
    fcntl.flock(f, fcntl.LOCK_EX)
    return f


def remove_folders_of_ended_processes() -> None:
    """Every folder of ours in the temporary folder whose owner has ended (its lock can be taken).
    A folder without .owner is left alone: not ours to judge."""
    for folder in Path(tempfile.gettempdir()).glob(f"{WORKDIR_PREFIX}*"):
        try:
            with open(folder / ".owner") as f:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)  # taken: its owner has ended
                shutil.rmtree(folder, ignore_errors=True)
        except OSError:  # held by a live process, no .owner, or gone meanwhile
            continue
