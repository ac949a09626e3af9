"""How a child process that ran libcosim ends (export/interop.py).

The FMUs of this project no longer need it: their native layer runs nothing at exit
(components/fmukit/workarounds.py; scripts/host_soak.py counts the exits). libcosim's own
destructors, though, crashed at the end of a process that had run many executions (about 1 run
in 12, docs/interop.md), after everything was written: its child processes leave with ``leave``,
which flushes, removes the unpacked FMUs and exits without the interpreter's teardown.
"""
from __future__ import annotations

import os
import sys


def cleanup() -> None:
    """Remove every temporary folder of this process (unpacked FMUs and SSP archives)."""
    from .master.slave import cleanup as unpacked_fmus
    from .systems.ssp import _cleanup as unpacked_ssps
    unpacked_fmus()
    unpacked_ssps()


def leave(code: int) -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    cleanup()
    os._exit(code)
