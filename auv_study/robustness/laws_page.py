"""The page's "Laws compared" part, from the campaigns that compare laws in one file
(campaigns.COMPARISONS): each law is a level of a factor with "components", so a new law is a new
level there and this part takes it with no code."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import figures
from .campaigns import COMPARISONS
from .results import failed, laws, laws_nominal, percentile
from .text import _f


def laws_section(out: Path, bounds, save, plt, speeds, steps) -> list[str]:
    envelope, mc = laws(out, COMPARISONS["envelope"]), laws(out, COMPARISONS["uncertainty"])
    if envelope is None and mc is None:
        return []
    lines = ["## Laws compared", "",
             "Each law is a level of one factor of `ssp/campaigns/envelope-laws.json` and `uncertainty-laws.json` "
             "(which FMUs fill the controller and the reference, docs/campaigns.md); a new law is a new level there. "
             "The paper's SMC and Fossen's integral SMC (`IntegralSMC.fmu`, Fossen 2021 eq. 16.479) run behind the "
             "planned reference; the recommended controller adds the disturbance observer and the path's governor.", ""]
    if envelope is not None:
        env = envelope.rows.merge(bounds, on=["U", "step_deg"], how="left")
        env["ratio"] = env["step.settling_1deg_s"] / env["bound_s"]
        env["stop_ratio"] = env["step.settling_1deg_s"] / env["stop_bound_s"]
        lines += [f"**The envelope** ({len(env) // len(envelope.levels)} cells per law, with the 1 N·m disturbance, "
                  "each against its cell's bound):", "",
                  "| law | median settling / bound | worst cell | median / stop-on-target bound | overshoot max (%) | "
                  "cells that hold the band | ripple p-p median (°) |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for level in envelope.levels:
            part = env[env[envelope.factor] == level]
            ratio = np.where(np.isfinite(part["ratio"].to_numpy(dtype=float)), part["ratio"].to_numpy(dtype=float),
                             np.inf)
            worst = part.iloc[int(np.argmax(ratio))]
            lines.append(f"| {level} | {_f(float(np.median(ratio)), '{:.3f}')} | {_f(float(ratio.max()), '{:.3f}')} "
                         f"({worst['U']:g} m/s, {worst['step_deg']:g}°) | "
                         f"{_f(float(np.median(np.where(np.isnan(part['stop_ratio']), np.inf, part['stop_ratio']))), '{:.3f}')} | "
                         f"{_f(float(part['step.overshoot_pct'].max()), '{:.1f}')} | "
                         f"{int((part['step.band_held'] == 1.0).sum())} of {len(part)} | "
                         f"{_f(float(part['step.steady_p2p_deg'].median()))} |")
        lines.append("")
        lines += figures.heatmaps(env, envelope.levels, speeds, steps, "ratio", "settling time / bound, per law",
                                  save, plt, "laws_envelope_ratio", vmax=2.0, labels={}, by=envelope.factor)
    if mc is not None:
        nominal = laws_nominal(mc)
        first = mc.levels[0]
        base = mc.rows[mc.rows[mc.factor] == first]["turn.settling_1deg_s"].to_numpy(dtype=float)
        n = len(base)
        lines += [f"**Under model error**: the Monte Carlo box above, the same {n} plants for every law (a Saltelli "
                  "design crossed with the law: paired draws). The paired ratio is each case's turn settling over "
                  f"{first}'s on the same plant, over the plants on which both settle (their number in brackets).", "",
                  "| law | failures | nominal turn (s) | turn settling p50 / p99 / max (s) | p99 / nominal | "
                  f"paired ratio to {first}, median | turn overshoot p99 (%) | ripple p50 / p99 (°) |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        loaded = {}
        for level in mc.levels:
            r = mc.rows[mc.rows[mc.factor] == level].reset_index(drop=True)
            loaded[level] = r
            turn = r["turn.settling_1deg_s"].to_numpy(dtype=float)
            q = percentile(turn, [50, 99, 100])
            both = np.isfinite(turn) & np.isfinite(base)  # the plants on which both settle
            paired = turn[both] / base[both]
            lines.append(f"| {level} | {int(failed(r).sum())} of {len(r)} | {_f(nominal[level].turn_s)} | "
                         + " / ".join(_f(float(x)) for x in q) + f" | {_f(float(q[1]) / nominal[level].turn_s)} | "
                         f"{_f(float(np.median(paired)) if len(paired) else None, '{:.3f}')} ({int(both.sum())}) | "
                         f"{_f(float(percentile(r['turn.overshoot_pct'], 99)), '{:.1f}')} | "
                         f"{_f(float(r['turn.steady_p2p_deg'].median()))} / "
                         f"{_f(float(r['turn.steady_p2p_deg'].quantile(0.99)))} |")
        lines.append("")
        from orchestrator.campaigns.sensitivity import rank_correlations
        numeric = [f for f in mc.rows.columns if f.endswith("_scale") or f in ("A_d", "T_d")]
        lines += ["What the turn's overshoot follows (Spearman's ρ with each factor, the two strongest):", ""]
        for level, r in loaded.items():
            rho = rank_correlations(r, numeric, "turn.overshoot_pct")
            top = sorted(numeric, key=lambda f: -abs(rho[f]))[:2]
            over = r["turn.overshoot_pct"].to_numpy(dtype=float)
            heavy = (r["m33_scale"] > 1.15).to_numpy()
            lines.append(f"- {level}: " + ", ".join(f"{f} {rho[f]:+.2f}" for f in top) +
                         f"; median overshoot {np.nanmedian(over[heavy]):.1f} % with m33 more than 15 % over the "
                         f"model, {np.nanmedian(over[~heavy]):.1f} % otherwise.")
        lines.append("")
        lines += figures.histograms(loaded, save, plt, labels={}, stem="laws_histograms")
    return lines
