"""What to do with a heading-loop run's log: the study's figures and metrics (the entry point
``orchestrator.next_steps``, see orchestrator/next_steps.py)."""
from __future__ import annotations

import shlex
from pathlib import Path

# the channels the study's plot and metrics read (auv_study/plotting.py, metrics.py)
NEEDED = ("plant", "reference")


def commands(system, log: Path) -> list[str]:
    if log.suffix.lower() != ".mcap" or not set(NEEDED) <= {c.name for c in system.components}:
        return []
    path = shlex.quote(str(log))
    figures = shlex.quote(str(log.with_suffix("")) + "_figures")
    return [f"python -m auv_study plot -o {figures} {path}", f"python -m auv_study metrics {path}"]
