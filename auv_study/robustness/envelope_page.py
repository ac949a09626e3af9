"""The page's envelope part: settling / bound and overshoot over the 48 cells, the calm envelope,
the actuators, and the paper's claims restated over the envelope."""
from __future__ import annotations

import numpy as np

from . import figures
from .campaigns import BEST, CONTROLLERS, TARGETS
from .text import _f


def envelope_section(env, present, speeds, steps, step_time, save, plt) -> list[str]:
    lines = ["## The speed envelope", "",
             f"Every controller turns from rest by each step at each constant speed (the step at t = {step_time:g} s, "
             "with the scenarios' disturbance, 1 N·m with an 8 s period), 60 s per run; the bound of each cell is "
             "the optimal control problem above with that disturbance ([robustness/bounds.csv](robustness/bounds.csv)). "
             "`ssp/campaigns/envelope-<controller>.json`, 48 cases each. × marks a cell that never settled "
             "within the run.", ""]
    lines += figures.heatmaps(env, present, speeds, steps, "ratio", "settling time / bound (× never settled)", save, plt,
                       "envelope_ratio", vmax=2.0)
    lines += figures.heatmaps(env, present, speeds, steps, "step.overshoot_pct", "overshoot (%)", save, plt,
                       "envelope_overshoot", fmt="{:.1f}", vmax=10.0, cmap="magma")
    lines += ["| controller | median settling / bound | worst cell | cells over 1.3 | never settled | "
              "overshoot max (%) | cells with overshoot > 2 % |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for c in present:
        part = env[env["controller"] == c]
        ratio = part["ratio"].to_numpy(dtype=float)
        fin = ratio[np.isfinite(ratio)]
        worst = part.loc[part["ratio"].fillna(np.inf).idxmax()]
        lines.append(f"| {CONTROLLERS[c]} | {_f(float(np.median(np.where(np.isfinite(ratio), ratio, np.inf))))} | "
                     f"{_f(float(worst['ratio']))} ({worst['U']:g} m/s, {worst['step_deg']:g}°) | "
                     f"{int((fin > 1.3).sum())} | {int((~np.isfinite(ratio)).sum())} | "
                     f"{_f(float(part['step.overshoot_pct'].max()), '{:.1f}')} | "
                     f"{int((part['step.overshoot_pct'] > 2.0).sum())} |")
    lines.append("")
    lines += other_bounds(env, present)
    lines += envelope_actuators(env, present, speeds, steps, save, plt)
    lines += envelope_claims(env, present, speeds)
    return lines


def _median(values) -> float:
    v = np.asarray(values, dtype=float)
    return float(np.median(np.where(np.isnan(v), np.inf, v)))  # never (NaN from inf / inf) counts as longest


def other_bounds(env, present) -> list[str]:
    """The same settling times against the two other bounds: the turn that stops on its target
    (never past it, at rest on it at the end of the hold) and the bound without the disturbance,
    which does not know the disturbance's phase in advance."""
    have_stop = "stop_ratio" in env and np.isfinite(env["stop_ratio"].to_numpy(dtype=float)).any()
    have_calm = "calm_ratio" in env
    if not (have_stop or have_calm):
        return []
    lines = ["Against the other bounds: the band bound above may enter the band while still moving and brake "
             "inside it, and it knows the disturbance's phase in advance. The stop-on-target bound adds \"never "
             "past the target, at rest on it at the end of the hold\" (`python -m auv_study bound "
             "--stop-on-target`; its column `stop_bound_s` in robustness/bounds.csv); the calm bound is the "
             "same problem without the disturbance (robustness/bounds-calm.csv).", "",
             "| controller | median / band bound | median / stop-on-target bound | worst / stop-on-target | "
             "median / calm bound | worst / calm |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for c in present:
        part = env[env["controller"] == c]
        cols = [_median(part["ratio"])]
        for col, have in (("stop_ratio", have_stop), ("calm_ratio", have_calm)):
            v = part[col].to_numpy(dtype=float) if have else np.array([np.nan])
            cols += [_median(v), float(np.nanmax(np.where(np.isnan(v), np.inf, v)))] if have else [None, None]
        lines.append(f"| {CONTROLLERS[c]} | " + " | ".join(_f(x, "{:.3f}") for x in cols) + " |")
    return lines + [""]


def calm_section(calm, present) -> list[str]:
    """The envelope without the disturbance: each controller against the calm bound."""
    lines = ["### The envelope without the disturbance", "",
             "The same 48 cells with A_d = 0 (`ssp/campaigns/envelope-calm-<controller>.json`), each against the bound "
             "without the disturbance ([robustness/bounds-calm.csv](robustness/bounds-calm.csv)).", "",
             "| controller | median settling / bound | worst cell | overshoot max (%) | cells that hold the band |",
             "| --- | ---: | ---: | ---: | ---: |"]
    for c in present:
        part = calm[calm["controller"] == c]
        ratio = np.where(np.isfinite(part["ratio"].to_numpy(dtype=float)), part["ratio"].to_numpy(dtype=float), np.inf)
        worst = part.iloc[int(np.argmax(ratio))]
        lines.append(f"| {CONTROLLERS[c]} | {_f(float(np.median(ratio)))} | {_f(float(ratio.max()))} "
                     f"({worst['U']:g} m/s, {worst['step_deg']:g}°) | {_f(float(part['step.overshoot_pct'].max()), '{:.1f}')} | "
                     f"{int((part['step.band_held'] == 1.0).sum())} of {len(part)} |")
    return lines + [""]


PHASE_NAMES = {0.0: "0", 0.5: "π/2", 1.0: "π", 1.5: "3π/2"}  # the phase in units of pi -> its name


def phase_name(phase_rad: float) -> str:
    return PHASE_NAMES.get(round(phase_rad / np.pi, 6), f"{phase_rad:.2f} rad")


def phases_section(phases, env, step_time: float) -> list[str]:
    """The recommended controller's envelope at four disturbance phases, each cell against its calm
    bound; the envelope's own phase first, for comparison."""
    limit = TARGETS["envelope_overshoot_pct"]
    lines = ["### The envelope at four phases of the disturbance", "",
             "The envelope's disturbance is zero at its step, and there the observer has seen nothing yet. Here the "
             "recommended controller turns one disturbance period in, after the observer has settled, at four phases "
             "of the same 1 N·m, 8 s disturbance (`ssp/campaigns/envelope-phases-best.json`, 192 cases). Each cell is "
             "against the calm bound, which knows no phase (the disturbed bound knows the phase in advance, and "
             "each of the three other phases would take 48 more optimal control problems).", "",
             "| disturbance phase at the start | median settling / calm bound | worst cell | overshoot max (%) | "
             f"cells with overshoot > {limit:g} % | cells that hold the band |", "| --- | ---: | ---: | ---: | ---: | ---: |"]

    def row(label, part, name_phase=False):
        ratio = part["calm_ratio"].to_numpy(dtype=float)
        ratio = np.where(np.isfinite(ratio), ratio, np.inf)
        worst = part.iloc[int(np.argmax(ratio))]
        over = part["step.overshoot_pct"].to_numpy(dtype=float)
        where = f"{worst['U']:g} m/s, {worst['step_deg']:g}°" + (f", {phase_name(worst['phase_d'])}" if name_phase else "")
        return (f"| {label} | {_f(float(np.median(ratio)), '{:.3f}')} | {_f(float(ratio.max()), '{:.3f}')} ({where}) | "
                f"{_f(float(over.max()), '{:.2f}')} | {int((over > limit).sum())} of {len(part)} | "
                f"{int((part['step.band_held'] == 1.0).sum())} of {len(part)} |")
    best = env[env["controller"] == BEST]
    if len(best) and "calm_ratio" in best:
        lines.append(row(f"the envelope itself (0, the step at {step_time:g} s)", best))
    for phase, part in phases.groupby("phase_d", sort=True):
        lines.append(row(phase_name(float(phase)), part))
    lines.append(row("all four", phases, name_phase=True))
    return lines + [""]


def envelope_actuators(env, present, speeds, steps, save, plt) -> list[str]:
    """Per speed, over the steps: both actuators saturated, the bow's share, the commands' activity."""
    cols = [("step.both_saturated", "both actuators saturated (share of the run)", "{:.1%}"),
            ("step.bow_share_before", "bow thruster's share of the moment", "{:.0%}"),
            ("step.sat_rudder", "rudder saturated (share of the run)", "{:.0%}"),
            ("step.tv_rudder", "rudder command total variation (× δmax)", "{:.1f}"),
            ("step.tv_bow", "bow command total variation (× max)", "{:.1f}")]
    lines = ["### The actuators over the envelope (median over the six steps at each speed)", ""]
    lines += figures.actuators(env, present, speeds, cols, save, plt)
    lines += ["| speed (m/s) | " + " | ".join(f"{u:g}" for u in speeds) + " |",
              "| --- |" + " ---: |" * len(speeds)]
    for c in present:
        part = env[env["controller"] == c]
        for col, label, pattern in cols[:2]:
            lines.append(f"| {CONTROLLERS[c]}: {label} | " +
                         " | ".join(_f(float(part.loc[part['U'] == u, col].median()), pattern) for u in speeds) + " |")
    lines.append("")
    return lines


def envelope_claims(env, present, speeds) -> list[str]:
    lines = ["### The paper's claims over the envelope", ""]
    if {"smc-ca", "smc-rudder"} <= set(present):
        by_speed = []
        for u in speeds:
            a = env[(env["controller"] == "smc-ca") & (env["U"] == u)].set_index("step_deg")["step.settling_1deg_s"]
            b = env[(env["controller"] == "smc-rudder") & (env["U"] == u)].set_index("step_deg")["step.settling_1deg_s"]
            ratio = (b / a).to_numpy(dtype=float)  # inf where the rudder alone never settled
            by_speed.append((u, float(np.median(np.where(np.isnan(ratio), np.inf, ratio))),
                             int((~np.isfinite(b.to_numpy(dtype=float))).sum())))
        lines += ["**Where allocation matters.** Settling time of SMC rudder-only over SMC-CA, median over the steps "
                  "(never: the rudder alone did not settle within 60 s):", "",
                  "| U (m/s) | " + " | ".join(f"{u:g}" for u, _, _ in by_speed) + " |",
                  "| --- |" + " ---: |" * len(by_speed),
                  "| rudder-only / CA | " + " | ".join(_f(x) for _, x, _ in by_speed) + " |",
                  "| rudder-only never settled (of 6) | " + " | ".join(str(n) for _, _, n in by_speed) + " |", ""]
        sat = env[env["controller"] == "smc-rudder"].groupby("U")["step.sat_rudder"].median()
        lines += ["SMC without allocation keeps its rudder saturated for a median share of the run of " +
                  ", ".join(f"{sat[u]:.0%} at {u:g} m/s" for u in speeds if u in sat.index) + ".", ""]
    if "pid-ca" in present:
        pid = env[env["controller"] == "pid-ca"]
        never = pid[~np.isfinite(pid["step.settling_1deg_s"].to_numpy(dtype=float))]
        big = pid[pid["step.overshoot_pct"] > 10.0]
        where = ("every cell" if len(never) == len(pid) else
                 ", ".join(f"{r.U:g} m/s {r.step_deg:g}°" for r in never.itertuples()))
        ripple = pid["step.steady_p2p_deg"].median()
        lines += [f"**Where PID fails.** PID-CA never settles into the 1° band in {len(never)} of {len(pid)} cells "
                  f"({where}): its steady oscillation is {ripple:.1f}° peak to peak (median over the cells), and it "
                  f"overshoots by more than 10 % in {len(big)} cells.", ""]
    return lines
