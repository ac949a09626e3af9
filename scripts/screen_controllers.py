"""Screen controller variants on a hard subset of the Monte Carlo, with the study's honest metrics.

    python scripts/screen_controllers.py smc-ca                       # the paper's law
    python scripts/screen_controllers.py smc-ca controller.observer_bandwidth=3
    python scripts/screen_controllers.py best reference.governor_gain=0   # the recommended one, no governor

The cases are those of ``ssp/campaigns/uncertainty-<controller>.json``: the 60 with the least
authority and the largest, slowest disturbance (the corners where the boundary layer's ripple is
widest), 59 drawn at random (seed 1) and case 435, the example of issue 17; 119 in all. Each
variant is the campaign's system with the given parameters on top. This is how the recommended
controller was chosen (docs/robustness.md, "Choosing the controller"); it prints one line per
variant: failures (robustness.failed), the turn's settling p50 / p99, overshoot max / p99, the
steady ripple's largest peak to peak.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

_SYSTEM, _CASES, _EXTRA = None, None, None


def hard_cases(cases) -> list[int]:
    """The screening subset's indices, from the factors alone (the same for every controller)."""
    def weakness(f):
        return (f["A_d"] / 2 + (1.3 - f["N_uud_scale"]) + 0.5 * (1.3 - f["b0_scale"]) + f["T_d"] / 16)
    weakest = [c.index for c in sorted(cases, key=lambda c: -weakness(c.factors))[:60]]
    drawn = np.random.default_rng(1).choice(len(cases), 60, replace=False).tolist()
    return sorted(set(weakest + drawn + [435]))


def _start(campaign_file: str, extra: dict) -> None:
    global _SYSTEM, _CASES, _EXTRA
    import orchestrator
    from orchestrator import campaigns
    c = campaigns.load(campaign_file, check_cases=False)
    _SYSTEM, _CASES, _EXTRA = orchestrator.check(c.system), {k.index: k for k in c.cases}, extra


def _case(index: int) -> dict:
    import orchestrator
    from auv_study.campaign_metrics import NEEDED
    from auv_study.metrics import result_metrics
    case = _CASES[index]
    result = orchestrator.simulate(_SYSTEM, parameters={**case.parameters, **_EXTRA}, output=None, record=NEEDED)
    first, turn = result_metrics(result, (0.0, 30.0)), result_metrics(result, (30.0, 80.0))
    return {"index": index, "status": "ok" if result.completed else "fault", **case.factors,
            **{f"first.{k}": getattr(first, k) for k in ("settling_1deg_s", "band_held", "steady_p2p_deg")},
            **{f"turn.{k}": getattr(turn, k) for k in ("settling_1deg_s", "band_held", "steady_p2p_deg",
                                                        "overshoot_pct", "steady_mean_deg")}}


def main(argv=None) -> int:
    import pandas as pd
    from auv_study.robustness import campaign_file, failed, percentile
    from orchestrator import campaigns
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("controller", help="the uncertainty campaign's suffix: smc-ca, smc-ca-planned, best, ...")
    ap.add_argument("set", nargs="*", metavar="COMPONENT.VARIABLE=VALUE", help="parameters on top of the system's")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--cases", type=int, default=None, help="only the first N of the subset (a quick check)")
    args = ap.parse_args(argv)
    path = campaign_file("uncertainty", args.controller)
    if not path.is_file():
        print(f"error: {path}: no such campaign file", file=sys.stderr)
        return 2
    extra = {}
    for item in args.set:
        name, _, value = item.partition("=")
        try:
            extra[name] = json.loads(value)
        except json.JSONDecodeError:
            extra[name] = value
    indices = hard_cases(campaigns.load(path, check_cases=False).cases)[:args.cases]
    started = time.monotonic()
    with ProcessPoolExecutor(args.workers, initializer=_start, initargs=(str(path), extra)) as pool:
        r = pd.DataFrame(list(pool.map(_case, indices, chunksize=4)))
    turn, over = r["turn.settling_1deg_s"], r["turn.overshoot_pct"]
    print(f"{args.controller} {' '.join(args.set)}: {len(r)} cases, {int(failed(r).sum())} fail; turn settling "
          f"p50 {percentile(turn, 50):.2f} / p99 {percentile(turn, 99):.2f} s; overshoot max {over.max():.1f} / "
          f"p99 {percentile(over, 99):.1f} %; ripple max {r['turn.steady_p2p_deg'].max():.2f}°  "
          f"({time.monotonic() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
