"""The page's model-uncertainty part: the Monte Carlo (table, figures, sensitivity, the SMC's
guarantee, the worst cases) and the margin chart (the box grown until something fails)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import figures
from .campaigns import CONTROLLERS, DIVERGED_DEG, RUNS, campaign_file
from .results import (failed, margin_results, nominal_case, percentile, sensitivity, smc_guarantee,
                      uncertainty_rows)
from .text import _f, _s


def margin_section(out: Path, save, plt) -> list[str]:
    """The box grown until the controllers fail, beside where the plant's authority falls below A_d."""
    found, levels, doc = margin_results(out, RUNS["margin"])
    if not found:
        return []
    lines = ["## The margin: the box grown until something fails", "",
             f"`ssp/campaigns/margin-<controller>.json`: scenario 3 with the six plant scales drawn in ±(30 + 20 g) % "
             f"and A_d in [0, 2 + 2 g] N·m, for g = {', '.join(f'{g:g}' for g in levels)} (±30 % and 2 N·m is the "
             f"Monte Carlo's box, ±50 % and 4 N·m the largest), {doc['design']['samples']} Latin-hypercube cases, "
             f"{doc['design']['samples'] // len(levels)} per level. Physics-limited: the plant's own τmax(U) at "
             "0.4 or 0.8 m/s below A_d.", ""]
    width = [30 + 20 * g for g in levels]
    table = ["| box (scales ±, A_d max) | " + " | ".join(f"±{w:g} %, {2 + 2 * g:g} N·m" for w, g in zip(width, levels)) + " |",
             "| --- |" + " ---: |" * len(levels)]
    for c, m in found.items():
        table.append(f"| {CONTROLLERS[c]}: cases that fail | " +
                     " | ".join(f"{f} of {n}" for f, n in zip(m.failures, m.cases)) + " |")
        table.append(f"| {CONTROLLERS[c]}: failures not physics-limited | " + " | ".join(str(n) for n in m.not_physics) + " |")
        first = next((w for w, x in zip(width, m.fail_share) if x > 0), None)
        lines.append(f"- {CONTROLLERS[c]}: the first failures at ±{first:g} %" if first is not None
                     else f"- {CONTROLLERS[c]}: no failure up to ±{width[-1]:g} % and {2 + 2 * levels[-1]:g} N·m")
    physics = list(found.values())[-1].physics_share
    table.append("| τmax(U) < A_d (physics-limited) | " + " | ".join(f"{100 * x:.0f} %" for x in physics) + " |")
    lines += [""] + figures.margin(found, width, physics, save, plt) + table + [""]
    return lines


def uncertainty_section(out: Path, present, save, plt, folder: Path) -> list[str]:
    """The Monte Carlo: its table, histograms, failure maps, sensitivity, the SMC's guarantee and
    the worst cases; the Sobol' indices also as csv files in ``folder``."""
    import json
    lines = ["## Model uncertainty", ""]
    loaded = uncertainty_rows(out, present)
    if not loaded:
        return lines + ["No Monte Carlo results yet.", ""]
    doc = json.loads(campaign_file("uncertainty", next(iter(loaded))).read_text())
    factors = list(doc["factors"])
    n_cases = len(next(iter(loaded.values())))
    lines += [f"Scenario 3's profile (30° then the 90° turn at 30 s, the speed 0.4 → 0.8 m/s at 40 s) with the plant's "
              "m33, N_ur, N_rr, N_uud, b0 and alpha each scaled by a factor uniform in [0.7, 1.3], the disturbance's "
              "amplitude uniform in [0, 2] N·m, its period in [4, 16] s and its phase in [0, 2π); the controller and the "
              f"allocator keep the nominal model. {n_cases} cases per controller: a Saltelli design of "
              f"{doc['design']['samples']} base points (SALib), whose every case is also a uniform draw, so that the "
              "same rows give the percentiles and the Sobol' indices. `ssp/campaigns/uncertainty-<controller>.json`.", "",
              f"A case fails when a step does not hold the 1° band: it never settles with the 5 s hold, or it is not "
              f"inside the band for a whole disturbance period at its window's end (a ripple wider than the band); "
              f"or the heading ends more than {DIVERGED_DEG:g}° off, or the run faults. The nominal column is the "
              "controller on the nominal plant. PID-CA and SMC rudder-only, which already fail to hold the band on the "
              "nominal envelope, and the reference model, superseded by the planned reference, are not in the Monte Carlo.", "",
              "| controller | failures | nominal turn (s) | turn settling p50 / p95 / p99 / max (s) | p99 / nominal | "
              "first step p99 (s) | turn overshoot p99 (%) | ripple p50 / p99 (°) |",
              "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    nominal = {}
    for c, r in loaded.items():
        nominal[c] = nominal_case(c)
        fail = failed(r)
        turn = r["turn.settling_1deg_s"].to_numpy(dtype=float)
        q = percentile(turn, [50, 95, 99, 100])
        first = percentile(r["first.settling_1deg_s"], 99)
        lines.append(f"| {CONTROLLERS[c]} | {int(fail.sum())} of {len(r)} | {_f(nominal[c].turn_s)} | "
                     + " / ".join(_f(float(x)) for x in q) + f" | {_f(float(q[2]) / nominal[c].turn_s)} | {_f(float(first))} | "
                     f"{_f(float(percentile(r['turn.overshoot_pct'], 99)), '{:.1f}')} | "
                     f"{_f(float(r['turn.steady_p2p_deg'].median()))} / {_f(float(r['turn.steady_p2p_deg'].quantile(0.99)))} |")
    lines.append("")
    lines += figures.histograms(loaded, save, plt)
    lines += ["Where the cases fail (red), over the disturbance's amplitude and period and the rudder's "
              "effectiveness:", ""]
    lines += figures.failure_maps(loaded, save, plt)
    # sensitivity
    lines += ["### What drives the worst cases", "",
              "Total Sobol' indices S_T of the turn's settling time (SALib, ± the 95 % bootstrap half-width; S1 too "
              "in the csv files beside the figures; a case that never settles counts at the longest settling time "
              "observed), and Spearman's rank correlation with the factor. The metric is bimodal (settled, or "
              "never), so 128 base points leave wide intervals: the ranking, three factors well above the rest, "
              "is firmer than the values.", ""]
    found = sensitivity(loaded, doc["design"], factors)
    table_rows = []
    for c, got in found.items():
        if isinstance(got, str):
            lines += [f"{CONTROLLERS[c]}: {got}", ""]
            continue
        s, rho = got
        ranked = sorted(factors, key=lambda f: -s["indices"][f]["ST"])
        table_rows.append(f"| {CONTROLLERS[c]} | " + ", ".join(
            f"{f} {s['indices'][f]['ST']:.2f} ± {s['indices'][f]['ST_conf']:.2f} (ρ {rho[f]:+.2f})" for f in ranked[:4]) +
            (f" | {s['replaced']} |"))
        with (folder / f"sobol_{c}.csv").open("w") as fcsv:
            fcsv.write("factor,S1,S1_conf,ST,ST_conf,spearman\n")
            for f in factors:
                i = s["indices"][f]
                fcsv.write(f"{f},{i['S1']:.4f},{i['S1_conf']:.4f},{i['ST']:.4f},{i['ST_conf']:.4f},{rho[f]:.4f}\n")
    lines += figures.sensitivity(found, factors, save, plt)
    lines += ["| controller | the four largest S_T (Spearman ρ) | never-settled cases counted at the max |",
              "| --- | --- | ---: |"] + table_rows + [""]
    # the SMC's guarantee
    if "smc-ca" in loaded:
        r = loaded["smc-ca"]
        g = smc_guarantee(r)
        met = g <= 1.0
        turn = r["turn.settling_1deg_s"].to_numpy(dtype=float)
        from components.models.smc import SMCParameters
        smc = SMCParameters()
        layer_deg = math.degrees(smc.phi / smc.lam)
        lines += ["### The sliding-mode gain's guarantee", "",
                  "K(U) = 1.4 τ̂max(U) must exceed the largest moment the nominal model gets wrong, |Δ| ≤ |m33 − m̂33| a_max "
                  "+ |d33 − d̂33| r_max + |b_r − b̂_r| δmax + |b_b − b̂_b| u_max + A_d, at both of the scenario's speeds "
                  "(`auv_study.robustness.smc_guarantee`, r_max = 0.4 rad/s, a_max = τmax / m33 of the plant).", "",
                  f"For SMC-CA the guarantee is met in {int(met.sum())} of {len(r)} cases and violated in "
                  f"{int((~met).sum())} (largest |Δ| / K = {g.max():.2f}). Turn settling p99: "
                  f"{_s(float(percentile(turn[met], 99))) if met.any() else '–'} "
                  f"where met, {_s(float(percentile(turn[~met], 99))) if (~met).any() else '–'} "
                  f"where violated; failures {int(failed(r)[met].sum())} and {int(failed(r)[~met].sum())}.", "",
                  f"What the guarantee gives is reaching the boundary layer, |s| ≤ φ, and there |e| may be as large as "
                  f"φ / λ = {layer_deg:.1f}°: the 1° band lies inside it, so a met guarantee does not promise settling, "
                  "and the failures come from the ripple the layer allows, not from a gain too low. It also assumes "
                  "the actuators deliver the command: where K exceeds the plant's own τmax(U), the allocator "
                  "saturates and only the authority, not K, bounds the correction.", ""]
    # worst cases
    lines += ["### The worst cases", "", "Each reruns as one fully logged run:", "",
              "| controller | case | turn settling (s) | " + " | ".join(factors) + " | rerun |",
              "| --- | ---: | ---: |" + " ---: |" * len(factors) + " --- |"]
    for c, r in loaded.items():
        key = r["turn.settling_1deg_s"].fillna(np.inf).replace(np.nan, np.inf)
        for idx in key.sort_values(ascending=False).index[:3]:
            w = r.loc[idx]
            lines.append(f"| {CONTROLLERS[c]} | {int(w['index'])} | {_f(float(w['turn.settling_1deg_s']))} | " +
                         " | ".join(f"{float(w[f]):.2f}" for f in factors) +
                         f" | `python -m orchestrator campaign rerun runs/robustness/uncertainty-{c} {int(w['index'])} "
                         f"-o case.mcap` |")
    lines.append("")
    return lines
