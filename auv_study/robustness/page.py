"""docs/robustness.md's results part, written from the campaigns' results in one order, each part's
inputs passed to it: the recommended controller against its targets, what limits it, the calm and
disturbed envelopes, the Monte Carlo, the margin chart."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .campaigns import BEST, CONTROLLERS, DOC, ENVELOPES, TARGETS, envelope_bounds, envelope_grid
from .envelope_page import calm_section, envelope_section, phases_section
from .laws_page import laws_section
from .results import (authority, best_planner, envelope_table, failed, monte_carlo_stats, nominal_case,
                      nominal_system, path_band_entry, percentile, phases_table, rows, stop_on_target_ratio,
                      uncertainty_rows)
from .text import _f
from .uncertainty_page import margin_section, uncertainty_section


def write(out: Path, doc: Path = DOC, figures: Path | None = None) -> Path:
    """Write the results part of docs/robustness.md (everything after RESULTS_MARK) and its figures."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = figures or doc.parent / "robustness"
    figures.mkdir(parents=True, exist_ok=True)
    rel = figures.relative_to(doc.parent) if figures.is_relative_to(doc.parent) else figures
    def save(fig, stem: str, alt: str) -> list[str]:
        """Write the figure; its markdown lines."""
        fig.savefig(figures / f"{stem}.png", dpi=90, bbox_inches="tight")
        plt.close(fig)
        return [f"![{alt}]({rel}/{stem}.png)", ""]

    env = envelope_table(out)
    import shutil
    shutil.copyfile(out / "bounds.csv", figures / "bounds.csv")  # the bound of every cell, kept with the page
    speeds, steps, step_time = envelope_grid()
    present = [c for c in CONTROLLERS if (env["controller"] == c).any()]
    mc_stats = monte_carlo_stats(uncertainty_rows(out, present))
    body = envelope_section(env, present, speeds, steps, step_time, save, plt)
    body += uncertainty_section(out, present, save, plt, figures)
    body += margin_section(out, save, plt)
    body += laws_section(out, envelope_bounds(out), save, plt, speeds, steps)
    try:
        calm = envelope_table(out, "envelope-calm")
    except FileNotFoundError:
        calm = None
    if calm is not None:
        import shutil
        shutil.copyfile(out / ENVELOPES["envelope-calm"][1], figures / ENVELOPES["envelope-calm"][1])
        body = calm_section(calm, [c for c in CONTROLLERS if (calm["controller"] == c).any()]) + body
    phases = phases_table(out)
    if phases is not None:
        body = phases_section(phases, env, step_time) + body
    lines = targets_section(env, mc_stats, calm, phases) + limits_section(env, out) + body
    text = doc.read_text() if doc.is_file() else "# The study beyond the paper\n\n" + RESULTS_MARK + "\n"
    head = text.split(RESULTS_MARK)[0]
    doc.write_text(head + RESULTS_MARK + "\n\n" + GENERATED_NOTE + "\n\n" + "\n".join(lines).rstrip() + "\n")
    return doc


RESULTS_MARK = "<!-- results: everything below is written by `python -m auv_study robustness` -->"
GENERATED_NOTE = ("Regenerate with `python -m auv_study robustness` (runs or resumes the campaigns into "
                  "`runs/robustness`, then writes this part and `docs/robustness/*.png`; "
                  "`--report-only` rewrites from the results already there).")


def targets_section(env, mc_stats: dict, calm=None, phases=None) -> list[str]:
    """Issue 17's targets for the recommended controller beside what the campaigns measured."""
    from ..bound import minimum_settling_time
    from ..paper import S3_SPEED, S3_TURN_RAD, WINDOWS
    t = TARGETS
    bound = minimum_settling_time(S3_TURN_RAD, S3_SPEED, disturbance=True, disturbance_time0=WINDOWS["scenario3"][0])
    s3 = nominal_case(BEST)
    part = env[env["controller"] == BEST]
    ratio = part["ratio"].to_numpy(dtype=float)
    ratio = np.where(np.isfinite(ratio), ratio, np.inf)
    over = part["step.overshoot_pct"].to_numpy(dtype=float)
    worst = part.iloc[int(np.argmax(ratio))]
    rows = [("scenario 3: settling / bound", f"≤ {t['s3_ratio']:.2f}",
             f"{s3.turn_s / bound.time_s:.3f} ({s3.turn_s:.2f} s / {bound.time_s:.2f} s)",
             s3.turn_s / bound.time_s <= t["s3_ratio"]),
            ("scenario 3: overshoot", f"≤ {t['s3_overshoot_pct']:g} %", f"{s3.overshoot_pct:.2f} %",
             s3.overshoot_pct <= t["s3_overshoot_pct"]),
            ("envelope (with the 1 N·m disturbance): median settling / bound", f"≤ {t['envelope_median_ratio']:.2f}",
             f"{np.median(ratio):.3f}", np.median(ratio) <= t["envelope_median_ratio"]),
            ("envelope: worst cell", f"≤ {t['envelope_worst_ratio']:.2f}",
             f"{ratio.max():.3f} ({worst['U']:g} m/s, {worst['step_deg']:g}°)", ratio.max() <= t["envelope_worst_ratio"]),
            ("envelope: overshoot in every cell", f"≤ {t['envelope_overshoot_pct']:g} %",
             f"max {over.max():.2f} %; {int((over > t['envelope_overshoot_pct']).sum())} of {len(over)} cells over",
             over.max() <= t["envelope_overshoot_pct"]),
            ("envelope: cells that hold the band", "all", f"{int((part['step.band_held'] == 1.0).sum())} of {len(part)}",
             bool((part["step.band_held"] == 1.0).all()))]
    if calm is not None and (calm["controller"] == BEST).any():
        q = calm[calm["controller"] == BEST]
        cr = np.where(np.isfinite(q["ratio"].to_numpy(dtype=float)), q["ratio"].to_numpy(dtype=float), np.inf)
        cw = q.iloc[int(np.argmax(cr))]
        rows.insert(3, ("envelope without the disturbance: median settling / bound", f"≤ {t['envelope_median_ratio']:.2f}",
                        f"{np.median(cr):.3f}", np.median(cr) <= t["envelope_median_ratio"]))
        rows.insert(5, ("envelope without the disturbance: worst cell", f"≤ {t['envelope_worst_ratio']:.2f}",
                        f"{cr.max():.3f} ({cw['U']:g} m/s, {cw['step_deg']:g}°)", cr.max() <= t["envelope_worst_ratio"]))
        cover = q["step.overshoot_pct"].to_numpy(dtype=float)
        rows.insert(7, ("envelope without the disturbance: overshoot in every cell", f"≤ {t['envelope_overshoot_pct']:g} %",
                        f"max {cover.max():.2f} %", cover.max() <= t["envelope_overshoot_pct"]))
    if phases is not None:  # the envelope's overshoot and band targets, at every phase of the disturbance
        over = phases["step.overshoot_pct"].to_numpy(dtype=float)
        rows += [("envelope at four phases of the disturbance: overshoot in every cell", f"≤ {t['envelope_overshoot_pct']:g} %",
                  f"max {over.max():.2f} %; {int((over > t['envelope_overshoot_pct']).sum())} of {len(over)} cells over",
                  over.max() <= t["envelope_overshoot_pct"]),
                 ("envelope at four phases of the disturbance: cells that hold the band", "all",
                  f"{int((phases['step.band_held'] == 1.0).sum())} of {len(phases)}",
                  bool((phases["step.band_held"] == 1.0).all()))]
    if BEST in mc_stats:
        m = mc_stats[BEST]
        rows += [("Monte Carlo: failures", f"{t['mc_failures']}", f"{m['failures']} of {m['cases']}",
                  m["failures"] <= t["mc_failures"]),
                 ("Monte Carlo: p99 turn settling / nominal", f"≤ {t['mc_p99_over_nominal']:.1f}",
                  (f"{_f(m['p99'] / m['nominal'])} ({_f(m['p99'])} s / {_f(m['nominal'])} s)" if math.isfinite(m["p99"])
                   else f"never: {m['failures'] / m['cases']:.1%} of the cases fail; over those that settle "
                        f"{m['p99_settled'] / m['nominal']:.2f} ({m['p99_settled']:.2f} s / {m['nominal']:.2f} s)"),
                  m["p99"] / m["nominal"] <= t["mc_p99_over_nominal"]),
                 ("Monte Carlo: turn overshoot p99", f"≤ {t['mc_overshoot_p99_pct']:g} %", f"{m['overshoot_p99']:.2f} %",
                  m["overshoot_p99"] <= t["mc_overshoot_p99_pct"])]
    lines = ["### The recommended controller against its targets", "",
             f"{CONTROLLERS[BEST]}: `ssp/{nominal_system(BEST).name}` and the campaigns' `-{BEST}` files. Every "
             "settling time here counts only if the heading then stays in the 1° band for 5 s and to the end of its "
             "window; a Monte Carlo case holds the band only if it is inside it for a whole disturbance period at "
             "the end.", "",
             "| target | wanted | measured | met |", "| --- | --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} | {'yes' if ok else '**no**'} |" for a, b, c, ok in rows]
    calm_bound = minimum_settling_time(S3_TURN_RAD, S3_SPEED, disturbance=False)
    stop_bound = minimum_settling_time(S3_TURN_RAD, S3_SPEED, disturbance=True, disturbance_time0=WINDOWS["scenario3"][0],
                                       stop_on_target=True)
    lines += ["", f"Scenario 3's turn against the other bounds: {s3.turn_s / stop_bound.time_s:.3f} × the bound of a "
              f"turn that stops on its target ({stop_bound.time_s:.2f} s), {s3.turn_s / calm_bound.time_s:.3f} × the "
              f"bound without the disturbance ({calm_bound.time_s:.2f} s, which does not know its phase in advance)."]
    missed = not all(ok for *_, ok in rows)
    return lines + ["", ("Why the misses are misses" if missed else "What limits each ratio") +
                    ", measured, is in \"What limits it\" below.", ""]


def margins_text(chosen) -> str:
    """The planned path's margins, as the limits section names them."""
    text = f"k_a = {chosen.authority_margin:g}"
    reserve = chosen.disturbance_bound
    if reserve and chosen.disturbance_share_long < 1.0:
        kept = chosen.disturbance_share_long * reserve
        text += (f" (braking with τ̂max − {reserve:g} N·m in a turn that is all slew"
                 + (f", τ̂max − {kept:g} N·m in one that holds the authority)" if kept else
                    ", with all of it in one that holds the authority)"))
    elif reserve:
        text += f" (braking with τ̂max − {reserve:g} N·m)"
    text += f" and k_j = {chosen.jerk_margin:g}"
    if chosen.jerk_margin_long:
        text += f" for a turn that is all slew and {chosen.jerk_margin_long:g} for one that holds the authority"
    return text


def long_turns_braking(brakes: list[float], brakes_long: list[float]) -> str:
    """How the 90 deg turns brake, beside the 10 deg steps' shares of the authority ``brakes``."""
    if brakes_long == brakes:
        return ", and the turns that hold the authority pay for it."
    if min(brakes_long) > 0.999:
        return (", while the 90° turns, which hold the authority, brake with all of it and are left with the jerk "
                "margin (\"The reserve per manoeuvre\" above).")
    return (f", and the 90° turns with {min(brakes_long):.2f}-{max(brakes_long):.2f} of it (\"The reserve per "
            "manoeuvre\" above).")


def limits_section(env, out: Path) -> list[str]:
    """What keeps the recommended controller from its targets: the physics or the controller, measured."""
    from dataclasses import replace
    part = env[env["controller"] == BEST]
    if not len(part):
        return []
    chosen = best_planner()
    from components.models.planner import braking_moment
    free = replace(chosen, authority_margin=1.0, jerk_margin=1.0, jerk_margin_long=0.0, disturbance_bound=0.0)
    path = np.array([path_band_entry(r.step_deg, r.U, chosen) / r.bound_s for r in part.itertuples()])
    ideal = np.array([path_band_entry(r.step_deg, r.U, free) / r.bound_s for r in part.itertuples()])
    aim = np.array([stop_on_target_ratio(r.step_deg) for r in part.itertuples()])
    loop = part["ratio"].to_numpy(dtype=float)
    margins = margins_text(chosen)
    stop = (part["stop_bound_s"] / part["bound_s"]).to_numpy(dtype=float) if "stop_bound_s" in part else np.array([])
    stop = stop[np.isfinite(stop)]
    stop_cost = (f"Stopping on the target itself costs little: the bound of a turn that never passes its target and "
                 f"ends at rest on it is {stop.min():.3f}-{stop.max():.3f} × the band bound (median "
                 f"{np.median(stop):.3f}). " if len(stop) else "")
    speeds = (0.4, 0.6, 0.8, 1.0)  # where the turns that hold the authority are slowest against their bound
    held = [chosen.model.tau_max(U) for U in speeds]
    authority_range = f"{min(held):.1f}-{max(held):.1f} N·m"
    short, long = math.radians(10.0), math.radians(90.0)
    brakes = [braking_moment(chosen, U, short) / tau for U, tau in zip(speeds, held)]
    brakes_long = [braking_moment(chosen, U, long) / tau for U, tau in zip(speeds, held)]
    past = (f"The path stops {math.degrees(chosen.stop_past_target):.2g}° past the target (at most "
            f"{100 * chosen.stop_past_share:g} % of the turn) and comes back, so it uses part of that far half. "
            if chosen.stop_past_target > 0.0 else "")
    lines = ["### What limits it", "",
             f"- **The band's far half, and the margins.** The bound may stop anywhere in the band, so it brakes "
             f"inside it and ends at the band's far edge; a turn that stops on its target enters the band later by "
             f"itself: for an ideal double integrator by {aim.min():.3f}-{aim.max():.3f} × (median {np.median(aim):.3f}; "
             f"the most for the 10° steps). " + past +
             f"The planned path alone, before any closed loop, enters the band at a "
             f"median {np.median(path):.3f} × the bound (worst {path.max():.3f}) with its margins, {margins}; with "
             f"none (k_a = k_j = 1, D̄ = 0) it would be {np.median(ideal):.3f} × (the rest: the far half it leaves "
             f"unused and the actuators' lag that the bound models). The closed loop adds a median "
             f"{np.median(loop / path):.3f} ×. "
             + stop_cost +
             "The rest is the margins, and the loop needs them: behind the paper's allocator, picked per cell after "
             "the fact from 21 uniform pairs, they reached neither the median nor the worst cell's target "
             "(\"Margins per manoeuvre\" above). The lag-compensating allocator gives the small steps, whose turn is "
             "all slew, the actuators' full rate, so their jerk margin can be high, though not 1 (the 10° steps then "
             f"overshoot at low speed, \"Braking with the disturbance in hand\"). What is left is mostly the braking: at 0.4-1.0 m/s the "
             f"disturbance, 1 N·m against {authority_range} of authority there, is kept in hand by braking the 10° "
             f"steps with {min(brakes):.2f}-{max(brakes):.2f} of the authority" + long_turns_braking(brakes, brakes_long),
             ""]
    r = rows(out, "uncertainty", BEST)
    if r is not None and len(r) and "turn.band_held" in r:
        fail = failed(r)
        if fail.any():
            f = r[fail]
            weak = np.minimum(authority(f, 0.4), authority(f, 0.8)) < f["A_d"].to_numpy()
            lines += [f"- **The Monte Carlo's {int(fail.sum())} failures.** In {int(weak.sum())} of them the plant's "
                      "own authority τmax(U) at one of the scenario's speeds is below the disturbance's amplitude "
                      "(the physics: no controller can hold the heading there); the other "
                      f"{int((~weak).sum())} are the controller's (A_d {f['A_d'].min():.2f}-{f['A_d'].max():.2f} N·m, "
                      f"steady peak to peak {f['turn.steady_p2p_deg'].median():.2f}° median).", ""]
        else:
            lines += ["- **The Monte Carlo holds everywhere.** No case of the box fails: the disturbance observer "
                      "removes the slow disturbance that the boundary layer alone left as a ripple wider than the "
                      f"band (steady peak to peak p99 {r['turn.steady_p2p_deg'].quantile(0.99):.2f}°, max "
                      f"{r['turn.steady_p2p_deg'].max():.2f}°).", ""]
        from scipy.stats import spearmanr
        over = r["turn.overshoot_pct"].to_numpy(dtype=float)
        ok = np.isfinite(over)
        rho = spearmanr(r.loc[ok, "m33_scale"], over[ok]).statistic
        heavy = r["m33_scale"] > 1.15
        planned = rows(out, "uncertainty", "smc-ca-planned")
        before = (f" (the planned reference without the governor: p99 {percentile(planned['turn.overshoot_pct'], 99):.1f} %)"
                  if planned is not None and len(planned) else "")
        lines += [f"- **A heavier vehicle than its model.** The turn's overshoot has a p99 of "
                  f"{percentile(over, 99):.2f} %{before}, median {np.nanmedian(over):.2f} %; with m33 more than 15 % "
                  f"over the model the median is {np.nanmedian(over[heavy]):.2f} % against "
                  f"{np.nanmedian(over[~heavy]):.2f} % otherwise (rank correlation with m33's scale {rho:+.2f}). The "
                  "governor measures the hull's shortfall from the heading's lag behind the path while it speeds up and "
                  "slows the path's clock to match, so that braking asks the same share of the authority.", ""]
    return lines
