"""Screen the planned reference's margins over the speed envelope, and what picking them per cell gives.

    python scripts/screen_margins.py            # with the scenarios' disturbance (envelope-best)
    python scripts/screen_margins.py --calm     # without it (envelope-calm-best, the calm bounds)

Every cell of ``ssp/campaigns/envelope[-calm]-best.json`` (the recommended controller) runs once as
the file sets it and once per pair of uniform margins of the grid (k_a 0.9, 0.95, 1; k_j 0.4 to 1),
jerk_margin_long off. A cell counts when it holds the band and overshoots by at most 2 % (the
envelope's targets, docs/robustness.md). It prints one line per setting: the median and worst
settling time over the cell's bound (docs/robustness/bounds[-calm].csv), the overshoot's maximum and
the cells that count; then the oracle: each cell's best pair, picked after the fact. No choice of
margins from the grid per manoeuvre does better than the oracle, so it says how far margins alone
can take the controller (docs/robustness.md, "Margins per manoeuvre"). About 4 min on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

AUTHORITY_MARGINS = (0.9, 0.95, 1.0)
JERK_MARGINS = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
OVERSHOOT_MAX_PCT = 2.0
_SYSTEM, _CASES = None, None


def _start(campaign_file: str) -> None:
    global _SYSTEM, _CASES
    import orchestrator
    from orchestrator import campaigns
    c = campaigns.load(campaign_file, check_cases=False)
    _SYSTEM, _CASES = orchestrator.check(c.system), c.cases


def _cell(job) -> dict:
    import orchestrator
    from auv_study.campaign_metrics import NEEDED
    from auv_study.metrics import result_metrics
    index, setting, extra, after = job
    case = _CASES[index]
    result = orchestrator.simulate(_SYSTEM, parameters={**case.parameters, **extra}, output=None, record=NEEDED)
    step = result_metrics(result, (after, float(result.time[-1])))
    return {"setting": setting, "U": case.factors["U"], "step_deg": case.factors["step_deg"],
            "settling_s": step.settling_1deg_s, "overshoot_pct": step.overshoot_pct, "band_held": step.band_held}


def settings() -> dict[str, dict]:
    out = {"as the file sets it": {}}
    for ka in AUTHORITY_MARGINS:
        for kj in JERK_MARGINS:
            out[f"k_a {ka:g}, k_j {kj:g}"] = {"reference.authority_margin": ka, "reference.jerk_margin": kj,
                                              "reference.jerk_margin_long": 0.0}
    return out


def main(argv=None) -> int:
    import numpy as np
    import pandas as pd
    from orchestrator import campaigns
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calm", action="store_true", help="the envelope without the disturbance")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--save", metavar="CSV", help="also write every run's row (setting, cell, ratio) to this file")
    args = ap.parse_args(argv)
    kind = "envelope-calm" if args.calm else "envelope"
    path = ROOT / "ssp" / "campaigns" / f"{kind}-best.json"
    bounds = pd.read_csv(ROOT / "docs" / "robustness" / ("bounds-calm.csv" if args.calm else "bounds.csv"))
    cases = campaigns.load(path, check_cases=False).cases
    after = json.loads(path.read_text())["metrics"][0]["after"]  # the step's time: the campaign's own window
    jobs = [(k.index, name, extra, after) for name, extra in settings().items() for k in cases]
    started = time.monotonic()
    with ProcessPoolExecutor(args.workers, initializer=_start, initargs=(str(path),)) as pool:
        r = pd.DataFrame(list(pool.map(_cell, jobs, chunksize=8)))
    r = r.merge(bounds[["U", "step_deg", "bound_s"]], on=["U", "step_deg"])
    counts = (r["band_held"] == 1) & (r["overshoot_pct"] <= OVERSHOOT_MAX_PCT)
    r["ratio"] = np.where(counts, r["settling_s"] / r["bound_s"], np.inf)
    if args.save:
        r.to_csv(args.save, index=False)
    print(f"{kind}, {len(cases)} cells: settling / bound; a cell counts if it holds the band and overshoots "
          f"<= {OVERSHOOT_MAX_PCT:g} %")
    for name, part in r.groupby("setting", sort=False):
        worst = part.loc[part["ratio"].idxmax()]
        print(f"  {name:22s} median {part['ratio'].median():.3f}  worst {part['ratio'].max():.3f} "
              f"({worst.U:g} m/s, {worst.step_deg:g} deg)  overshoot max {part['overshoot_pct'].max():5.2f} %  "
              f"cells that count {int(np.isfinite(part['ratio']).sum())} of {len(part)}")
    grid = r[r["setting"] != "as the file sets it"]
    best = grid.loc[grid.groupby(["U", "step_deg"])["ratio"].idxmin()]
    print(f"oracle (each cell's best pair of the grid): median {best['ratio'].median():.3f}, "
          f"worst {best['ratio'].max():.3f}")
    print(best.pivot(index="U", columns="step_deg", values="ratio").round(3).to_string())
    print(f"({time.monotonic() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
