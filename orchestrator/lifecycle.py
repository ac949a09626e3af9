"""How a process that ran FMUs in-process ends.

FMUs that run Python in the host process (pythonfmu 0.7) tear the interpreter down in a C++
static destructor at exit; that destructor reads memory already freed (pythonfmu issues #228,
#229) and aborts about one process in a hundred ("corrupted double-linked list", exit 134) after
all work is done and every file is closed. Our command-line entry points therefore end with
``leave``: flush, remove this process's unpacked FMUs, and exit without the teardown.
"""
from __future__ import annotations

import os
import sys


def leave(code: int) -> None:
    from .master.slave import cleanup

    sys.stdout.flush()
    sys.stderr.flush()
    cleanup()
    os._exit(code)
