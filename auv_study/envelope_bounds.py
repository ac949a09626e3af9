"""The bound of every cell of the speed envelope (``auv_study.bound`` per speed and step), cached.

Each cell is an optimal control problem of about ten seconds; the table is computed once per
campaign grid and disturbance and kept as ``bounds.csv`` beside the campaign results.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from components.models.plant import PlantParameters

FIELDS = ["U", "step_deg", "bound_s", "bang_bang_s", "status"]


def compute(speeds, steps_deg, step_time: float, band_deg: float = 1.0, disturbance: bool = True,
            processes: int = 1) -> list[dict]:
    """Rows U, step_deg, bound_s for the grid; the disturbance is the plant's default, the step at
    ``step_time`` into it."""
    cells = [(float(U), float(s), step_time, band_deg, disturbance) for U in speeds for s in steps_deg]
    if processes > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(processes) as pool:
            return list(pool.map(_cell, cells))
    return [_cell(c) for c in cells]


def _cell(cell) -> dict:
    from .bound import minimum_settling_time
    U, step_deg, step_time, band_deg, disturbance = cell
    b = minimum_settling_time(math.radians(step_deg), U, math.radians(band_deg), plant=PlantParameters(),
                              disturbance=disturbance, disturbance_time0=step_time)
    return {"U": U, "step_deg": step_deg, "bound_s": b.time_s, "bang_bang_s": b.bang_bang_s,
            "status": b.status.splitlines()[0][:80]}


def load_or_compute(path: Path, speeds, steps_deg, step_time: float, processes: int = 1,
                    disturbance: bool = True) -> list[dict]:
    """The cached table if it covers the grid, else computed and written to ``path`` (one file per
    disturbance setting: the caller names it)."""
    want = {(float(U), float(s)) for U in speeds for s in steps_deg}
    if path.is_file():
        with path.open() as f:
            rows = [{k: (v if k == "status" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]
        if {(r["U"], r["step_deg"]) for r in rows} >= want:
            return [r for r in rows if (r["U"], r["step_deg"]) in want]
    rows = compute(speeds, steps_deg, step_time, disturbance=disturbance, processes=processes)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
    return rows
