"""The one line ``orchestrator run`` prints after a run: what to do with its log next.

The master's own tools (``info``, ``convert``, Foxglove for an MCAP file) come first; projects add
theirs through the entry-point group ``orchestrator.next_steps``: a callable
``(system, log: Path) -> list[str]`` of commands that apply to this system (none when they do not;
``auv_study.next_steps`` is the example). A plug-in that fails is left out, never the run's fault.
"""
from __future__ import annotations

import shlex
from importlib.metadata import entry_points
from pathlib import Path

GROUP = "orchestrator.next_steps"


def line(system, log: Path) -> str:
    """``next: ...``: the commands, joined on one line."""
    path = shlex.quote(str(log))
    if log.suffix.lower() == ".mcap":
        steps = [f"python -m orchestrator info {path}",
                 f"python -m orchestrator convert {path} -o {shlex.quote(str(log.with_suffix('.csv')))}"]
    else:
        steps = []
    for ep in entry_points(group=GROUP):
        try:
            steps += [str(s) for s in ep.load()(system, log)]
        except Exception:  # a broken plug-in costs its hint only
            continue
    if log.suffix.lower() == ".mcap":
        steps.append("open it in Foxglove (File > Open local file)")
    return "next: " + "; ".join(steps) if steps else ""
