"""The study's campaigns: which controllers run which campaign files, running what is missing of
them (``run``), and the envelope's grid and bounds."""
from __future__ import annotations

import time
from pathlib import Path

from .. import examples
from ..metrics import RECOMMENDED_LABEL

DOC = Path("docs") / "robustness.md"  # relative to the current folder, as every default output
CONTROLLERS = {  # campaign suffix -> label, in the order of the figures
    "smc-ca": "SMC-CA",
    "smc-rudder": "SMC rudder-only",
    "pid-ca": "PID-CA",
    "smc-ca-refmodel": "SMC-CA + reference model",
    "smc-ca-planned": "SMC-CA + planned reference",
    "best": RECOMMENDED_LABEL,
}
BEST = "best"
# The campaigns each controller runs. The Monte Carlo asks how the paper's law, the planned reference
# and the recommended controller hold under model error: PID-CA and SMC rudder-only already fail to
# hold the band on the nominal envelope, and the reference model is superseded by the planned
# reference; their uncertainty files still run on their own (`campaign run`). The margin chart grows
# the box for the paper's law and the recommended controller; the envelope at four phases of the
# disturbance asks whether the recommended controller's envelope holds beyond the envelope's one phase.
RUNS = {"envelope": tuple(CONTROLLERS), "uncertainty": ("smc-ca", "smc-ca-planned", "best"),
        "margin": ("smc-ca", "best"), "envelope-calm": ("smc-ca", "smc-ca-planned", "best"),
        "envelope-phases": (BEST,)}
# Each envelope kind's disturbance (the plant's 1 N.m, 8 s sine, or none) and the file of its bounds.
ENVELOPES = {"envelope": (True, "bounds.csv"), "envelope-calm": (False, "bounds-calm.csv")}
# The envelope whose cells also get the bound of a turn that stops on its target (16 s a cell more).
STOP_ON_TARGET = ("envelope",)
KINDS = tuple(RUNS)
# Campaigns that compare laws in one file (a factor with "components": which FMUs fill the loop);
# a new law is a level of these files, and the page's "Laws compared" takes it.
COMPARISONS = {"envelope": "envelope-laws", "uncertainty": "uncertainty-laws"}
TARGETS = {  # issue 30 (issue 17's, with the worst cell 1.15 and the overshoot p99 3 %), for the recommended controller
    "s3_ratio": 1.03, "s3_overshoot_pct": 1.0,
    "envelope_median_ratio": 1.05, "envelope_worst_ratio": 1.15, "envelope_overshoot_pct": 2.0,
    "mc_failures": 0, "mc_p99_over_nominal": 1.5, "mc_overshoot_p99_pct": 3.0,
}
# What the page claims, measured over the full envelope (docs/robustness.md) and checked by
# tests/study/test_robustness.py on cells of it: the worst settling / bound of the planned reference
# and of the recommended controller.
CLAIMS = {"envelope_worst_ratio": 1.25, "best_envelope_worst_ratio": 1.15}
# A Monte Carlo case fails when a step does not hold the 1 deg band (never settled with the 5 s
# hold, or not in the band for a whole disturbance period at the window's end), the heading ends
# more than 5 deg off, or the run did not finish ok.
DIVERGED_DEG = 5.0


def campaign_file(kind: str, controller: str, folder: Path | None = None) -> Path:
    """The campaign file of ``kind`` and ``controller``: the shipped one, or the one in ``folder``."""
    return (folder or examples.source() / examples.CAMPAIGNS) / f"{kind}-{controller}.json"


def run(out: Path, workers: int | None = None, scheduler: str | None = None, kinds=KINDS,
        controllers=tuple(CONTROLLERS), progress: bool | None = None, announce=print) -> None:
    """Run what is missing of every campaign (``--resume`` semantics) and the envelope's bounds."""
    from orchestrator import campaigns

    folder = examples.systems(out) / examples.CAMPAIGNS  # files whose FMUs this install may build
    for kind in kinds:
        for c in controllers:
            if c not in RUNS[kind]:
                continue
            started = time.monotonic()
            campaign = campaigns.load(campaign_file(kind, c, folder))
            campaigns.run(campaign, out / f"{kind}-{c}", workers=workers, scheduler=scheduler, resume=True,
                          progress=progress, announce=announce)
            announce(f"{kind}-{c}: {time.monotonic() - started:.0f} s")
    for kind, name in COMPARISONS.items():
        if kind in kinds:
            started = time.monotonic()
            campaign = campaigns.load(folder / f"{name}.json")
            campaigns.run(campaign, out / name, workers=workers, scheduler=scheduler, resume=True,
                          progress=progress, announce=announce)
            announce(f"{name}: {time.monotonic() - started:.0f} s")
    for kind in ENVELOPES:
        if kind in kinds:
            started = time.monotonic()
            envelope_bounds(out, processes=workers or 2, kind=kind)
            announce(f"bounds of {kind}: {time.monotonic() - started:.0f} s")


def envelope_grid() -> tuple[list[float], list[float], float]:
    """Speeds, steps and the step time of the envelope campaigns (the first controller's file)."""
    import json
    doc = json.loads(campaign_file("envelope", next(iter(CONTROLLERS))).read_text())
    table = doc["set"]["reference.heading_table_deg"]          # "0 0; <t> {step_deg}"
    step_time = float(table.split(";")[1].split()[0])
    return doc["factors"]["U"]["values"], doc["factors"]["step_deg"]["values"], step_time


def envelope_bounds(out: Path, processes: int = 1, kind: str = "envelope"):
    from .. import envelope_bounds as eb
    speeds, steps, step_time = envelope_grid()
    disturbance, name = ENVELOPES[kind]
    import pandas as pd
    return pd.DataFrame(eb.load_or_compute(out / name, speeds, steps, step_time, processes=processes,
                                           disturbance=disturbance, stop_on_target=kind in STOP_ON_TARGET))
