"""The bound of every cell of the speed envelope (``auv_study.bound`` per speed and step), cached.

Each cell is an optimal control problem of about ten seconds; the table is computed once per
campaign grid and disturbance and kept as ``bounds.csv`` beside the campaign results. With
``stop_on_target`` each cell also has the bound of a turn that never passes its target and ends at
rest on it (``stop_bound_s``, about sixteen seconds more a cell), the second bound every ratio of
the envelope is given against.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from components.models.plant import PlantParameters

FIELDS = ["U", "step_deg", "bound_s", "bang_bang_s", "status", "stop_bound_s"]


def compute(speeds, steps_deg, step_time: float, band_deg: float = 1.0, disturbance: bool = True,
            processes: int = 1, stop_on_target: bool = False, band: bool = True) -> list[dict]:
    """Rows U, step_deg, bound_s (NaN unless ``band``) and stop_bound_s (NaN unless
    ``stop_on_target``) for the grid; the disturbance is the plant's default, the step at
    ``step_time`` into it."""
    cells = [(float(U), float(s), step_time, band_deg, disturbance, stop_on_target, band)
             for U in speeds for s in steps_deg]
    if processes > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(processes) as pool:
            return list(pool.map(_cell, cells))
    return [_cell(c) for c in cells]


def _cell(cell) -> dict:
    from .bound import minimum_settling_time
    U, step_deg, step_time, band_deg, disturbance, stop_on_target, band = cell
    kw = dict(plant=PlantParameters(), disturbance=disturbance, disturbance_time0=step_time)
    row = {"U": U, "step_deg": step_deg, "bound_s": math.nan, "bang_bang_s": math.nan, "status": "",
           "stop_bound_s": math.nan}
    if band:
        b = minimum_settling_time(math.radians(step_deg), U, math.radians(band_deg), **kw)
        row.update(bound_s=b.time_s, bang_bang_s=b.bang_bang_s, status=b.status.splitlines()[0][:80])
    if stop_on_target:
        row["stop_bound_s"] = minimum_settling_time(math.radians(step_deg), U, math.radians(band_deg),
                                                    stop_on_target=True, **kw).time_s
    return row


def load_or_compute(path: Path, speeds, steps_deg, step_time: float, processes: int = 1,
                    disturbance: bool = True, stop_on_target: bool = False) -> list[dict]:
    """The cached table if it covers the grid (with the stop-on-target bounds, if asked for), else
    computed and written to ``path`` (one file per disturbance setting: the caller names it). A
    table without the stop-on-target bounds keeps its band bounds and gets the others."""
    want = {(float(U), float(s)) for U in speeds for s in steps_deg}
    rows = []
    if path.is_file():
        with path.open() as f:
            rows = [{k: (v if k == "status" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]
        for r in rows:
            r.setdefault("stop_bound_s", math.nan)
        rows = [r for r in rows if (r["U"], r["step_deg"]) in want]
        if {(r["U"], r["step_deg"]) for r in rows} >= want and \
                (not stop_on_target or all(math.isfinite(r["stop_bound_s"]) for r in rows)):
            return rows
    if rows and {(r["U"], r["step_deg"]) for r in rows} >= want:  # only the stop-on-target bounds are missing
        stops = compute(speeds, steps_deg, step_time, disturbance=disturbance, processes=processes,
                        stop_on_target=True, band=False)
        by_cell = {(r["U"], r["step_deg"]): r["stop_bound_s"] for r in stops}
        rows = [{**r, "stop_bound_s": by_cell[(r["U"], r["step_deg"])]} for r in rows]
    else:
        rows = compute(speeds, steps_deg, step_time, disturbance=disturbance, processes=processes,
                       stop_on_target=stop_on_target)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
    return rows
