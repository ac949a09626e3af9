"""``python -m auv_study robustness``: the study beyond the paper, regenerated in one command.

It runs (or resumes) the shipped campaigns, the speed envelope and the model uncertainty, for every
controller, computes the bound of every envelope cell, and writes ``docs/robustness.md``'s results
part with its figures: heatmaps of settling / bound, failure maps, Monte Carlo histograms and
percentiles, the sensitivity ranking, the worst cases with the command that reruns each, and the
paper's claims restated over the whole envelope.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from components.models.physics import VehicleModel

from . import examples

DOC = Path("docs") / "robustness.md"  # relative to the current folder, as every default output
CONTROLLERS = {  # campaign suffix -> label, in the order of the figures
    "smc-ca": "SMC-CA",
    "smc-rudder": "SMC rudder-only",
    "pid-ca": "PID-CA",
    "smc-ca-refmodel": "SMC-CA + reference model",
    "smc-ca-planned": "SMC-CA + planned reference",
    "best": "Recommended (observer + governed plan)",
}
BEST = "best"
# The campaigns each controller runs. The Monte Carlo asks how the paper's law, the planned reference
# and the recommended controller hold under model error: PID-CA and SMC rudder-only already fail to
# hold the band on the nominal envelope, and the reference model is superseded by the planned
# reference; their uncertainty files still run on their own (`campaign run`). The margin chart grows
# the box for the paper's law and the recommended controller.
RUNS = {"envelope": tuple(CONTROLLERS), "uncertainty": ("smc-ca", "smc-ca-planned", "best"),
        "margin": ("smc-ca", "best"), "envelope-calm": ("smc-ca", "smc-ca-planned", "best")}
# Each envelope kind's disturbance (the plant's 1 N.m, 8 s sine, or none) and the file of its bounds.
ENVELOPES = {"envelope": (True, "bounds.csv"), "envelope-calm": (False, "bounds-calm.csv")}
KINDS = tuple(RUNS)
TARGETS = {  # issue 17, for the recommended controller
    "s3_ratio": 1.03, "s3_overshoot_pct": 1.0,
    "envelope_median_ratio": 1.05, "envelope_worst_ratio": 1.20, "envelope_overshoot_pct": 2.0,
    "mc_failures": 0, "mc_p99_over_nominal": 1.5, "mc_overshoot_p99_pct": 5.0,
}
# What the page claims of the recommended controller and the planned reference, measured over the full
# envelope (docs/robustness.md) and checked by tests/test_robustness.py on its tightest cells.
CLAIMS = {"envelope_worst_ratio": 1.25}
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
    from . import envelope_bounds as eb
    speeds, steps, step_time = envelope_grid()
    disturbance, name = ENVELOPES[kind]
    import pandas as pd
    return pd.DataFrame(eb.load_or_compute(out / name, speeds, steps, step_time, processes=processes,
                                           disturbance=disturbance))


# ---------------------------------------------------------------- reading the results

def rows(out: Path, kind: str, controller: str):
    from orchestrator import campaigns
    folder = out / f"{kind}-{controller}"
    if not (folder / "results.parquet").is_file() and not (folder / "parts").is_dir():
        return None
    return campaigns.read_rows(folder)


def envelope_table(out: Path, kind: str = "envelope"):
    """One row per (controller, U, step): the metrics with the bound and settling / bound."""
    import pandas as pd
    frames = []
    for c in CONTROLLERS:
        r = rows(out, kind, c)
        if r is None:
            continue
        r = r.copy()
        r["controller"] = c
        frames.append(r)
    if not frames:
        raise FileNotFoundError(f"{out}: no {kind} results; run `python -m auv_study robustness` first")
    bounds = envelope_bounds(out, kind=kind)
    table = pd.concat(frames, ignore_index=True).merge(bounds, left_on=["U", "step_deg"],
                                                       right_on=["U", "step_deg"], how="left")
    table["ratio"] = table["step.settling_1deg_s"] / table["bound_s"]
    return table


def failed(r):
    """Boolean per Monte Carlo row: a step did not hold the band (never settled with the 5 s hold,
    or not inside it for a whole disturbance period at its window's end), the heading ended off, or
    the run was not ok."""
    held = (r["first.band_held"] == 1.0) & (r["turn.band_held"] == 1.0)
    off = np.abs(r["turn.steady_mean_deg"]) > DIVERGED_DEG
    return (r["status"] != "ok") | ~held | off


@dataclass
class Nominal:
    first_s: float
    turn_s: float
    overshoot_pct: float


def nominal_system(controller: str) -> Path:
    """The system file the controller's Monte Carlo varies (its campaign file names it)."""
    import json
    path = campaign_file("uncertainty", controller)
    return (path.parent / json.loads(path.read_text())["system"]).resolve()


@lru_cache(maxsize=None)
def nominal_case(controller: str) -> Nominal:
    """The controller on scenario 3 with the nominal plant (the Monte Carlo's reference point)."""
    import orchestrator
    from .metrics import result_metrics
    from .paper import WINDOWS
    result = orchestrator.simulate(nominal_system(controller), output=None, build=False)
    first, turn = (0.0, WINDOWS["scenario3"][0]), WINDOWS["scenario3"]
    m1, m2 = result_metrics(result, first), result_metrics(result, turn)
    return Nominal(m1.settling_1deg_s, m2.settling_1deg_s, m2.overshoot_pct)


# ---------------------------------------------------------------- the SMC's guarantee

def smc_guarantee(r, speeds=(0.4, 0.8), rate_max: float = 0.4):
    """Largest model error over the turn, as a share of the switching gain, per Monte Carlo case.

    The SMC's sliding condition holds where K(U) >= |Delta| + eta, Delta the moment the nominal
    model gets wrong: |Delta| <= |m33 - m33_hat| a_max + |d33 - d33_hat|(U, r_max) r_max
    + |b_r - b_r_hat| delta_max + |b_b - b_b_hat| u_max + A_d, with a_max the plant's largest
    acceleration, tau_max(U) / m33, and r_max the turn's largest rate. K(U) = K_factor tau_max_hat(U).
    The worst of the scenario's two speeds is returned (> 1: the guarantee is violated).
    """
    from components.models.smc import SMCParameters
    nominal = VehicleModel()
    K_factor = SMCParameters().K_factor
    worst = np.zeros(len(r))
    for U in speeds:
        m = r["m33_scale"].to_numpy() * nominal.m33
        N_ur, N_rr = nominal.N_ur * r["N_ur_scale"].to_numpy(), nominal.N_rr * r["N_rr_scale"].to_numpy()
        b_r = nominal.b_rudder(U) * r["N_uud_scale"].to_numpy()
        b_b = nominal.b0 * r["b0_scale"].to_numpy() * np.exp(-nominal.alpha * r["alpha_scale"].to_numpy() * U * U)
        tau_max = b_r * nominal.delta_max + b_b * nominal.u_bow_max
        d_true = (-N_ur * U - N_rr * rate_max) * rate_max
        d_hat = nominal.d33(U, rate_max) * rate_max
        delta = (np.abs(m - nominal.m33) * tau_max / m + np.abs(d_true - d_hat)
                 + np.abs(b_r - nominal.b_rudder(U)) * nominal.delta_max
                 + np.abs(b_b - nominal.b_bow(U)) * nominal.u_bow_max + r["A_d"].to_numpy())
        worst = np.maximum(worst, delta / (K_factor * nominal.tau_max(U)))
    return worst


# ---------------------------------------------------------------- the page

def percentile(values, q):
    """Percentiles in which a never (inf or NaN) counts as the longest: the order statistic at or
    above q, so that an inf is reported as never, not as NaN."""
    v = np.asarray(values, dtype=float)
    return np.percentile(np.where(np.isnan(v), np.inf, v), q, method="higher")


def _s(x) -> str:
    """A time in seconds, or never."""
    return _f(x) + ("" if _f(x) in ("never", "–") else " s")


def _f(x, pattern="{:.2f}") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "never" if isinstance(x, float) and x > 0 else "–"
    return pattern.format(x)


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
    mc_stats: dict = {}
    body = envelope_section(env, present, speeds, steps, step_time, save, plt)
    body += uncertainty_section(out, present, save, plt, figures, mc_stats)
    body += margin_section(out, save, plt)
    try:
        calm = envelope_table(out, "envelope-calm")
    except FileNotFoundError:
        calm = None
    if calm is not None:
        import shutil
        shutil.copyfile(out / ENVELOPES["envelope-calm"][1], figures / ENVELOPES["envelope-calm"][1])
        body = calm_section(calm, [c for c in CONTROLLERS if (calm["controller"] == c).any()]) + body
    lines = targets_section(env, mc_stats, calm) + limits_section(env, out) + body
    text = doc.read_text() if doc.is_file() else "# The study beyond the paper\n\n" + RESULTS_MARK + "\n"
    head = text.split(RESULTS_MARK)[0]
    doc.write_text(head + RESULTS_MARK + "\n\n" + GENERATED_NOTE + "\n\n" + "\n".join(lines).rstrip() + "\n")
    return doc


RESULTS_MARK = "<!-- results: everything below is written by `python -m auv_study robustness` -->"
GENERATED_NOTE = ("Regenerate with `python -m auv_study robustness` (runs or resumes the campaigns into "
                  "`runs/robustness`, then writes this part and `docs/robustness/*.png`; "
                  "`--report-only` rewrites from the results already there).")


def _heatmaps(env, present, speeds, steps, column, title, save, plt, stem, fmt="{:.2f}", vmax=None, cmap="viridis"):
    n = len(present)
    fig, axes = plt.subplots(1, n, figsize=(3.7 * n, 3.8), squeeze=False)
    for ax, c in zip(axes[0], present):
        part = env[env["controller"] == c]
        grid = np.full((len(steps), len(speeds)), np.nan)
        for _, r in part.iterrows():
            grid[steps.index(r["step_deg"]), speeds.index(r["U"])] = r[column]
        shown = np.where(np.isfinite(grid), grid, np.nan)
        im = ax.imshow(shown, origin="lower", aspect="auto", cmap=cmap, vmin=1.0 if column == "ratio" else 0.0,
                       vmax=vmax)
        for (i, j), v in np.ndenumerate(grid):
            ax.text(j, i, "×" if not np.isfinite(v) else fmt.format(v), ha="center", va="center", fontsize=7.5,
                    color="red" if not np.isfinite(v) else "w")
        ax.set_xticks(range(len(speeds)), [f"{u:g}" for u in speeds], fontsize=7)
        ax.set_yticks(range(len(steps)), [f"{s:g}" for s in steps], fontsize=7)
        ax.set(xlabel="U (m/s)", ylabel="step (deg)" if c == present[0] else None, title=CONTROLLERS[c])
        ax.title.set_fontsize(8)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
    fig.suptitle(title, fontsize=9)
    return save(fig, stem, title)


def envelope_section(env, present, speeds, steps, step_time, save, plt) -> list[str]:
    lines = ["## The speed envelope", "",
             f"Every controller turns from rest by each step at each constant speed (the step at t = {step_time:g} s, "
             "with the scenarios' disturbance, 1 N·m with an 8 s period), 60 s per run; the bound of each cell is "
             "the optimal control problem above with that disturbance ([robustness/bounds.csv](robustness/bounds.csv)). "
             "`ssp/campaigns/envelope-<controller>.json`, 48 cases each. × marks a cell that never settled "
             "within the run.", ""]
    lines += _heatmaps(env, present, speeds, steps, "ratio", "settling time / bound (× never settled)", save, plt,
                       "envelope_ratio", vmax=2.0)
    lines += _heatmaps(env, present, speeds, steps, "step.overshoot_pct", "overshoot (%)", save, plt,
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
    lines += envelope_actuators(env, present, speeds, steps, save, plt)
    lines += envelope_claims(env, present, speeds)
    return lines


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


def envelope_actuators(env, present, speeds, steps, save, plt) -> list[str]:
    """Per speed, over the steps: both actuators saturated, the bow's share, the commands' activity."""
    cols = [("step.both_saturated", "both actuators saturated (share of the run)", "{:.1%}"),
            ("step.bow_share_before", "bow thruster's share of the moment", "{:.0%}"),
            ("step.sat_rudder", "rudder saturated (share of the run)", "{:.0%}"),
            ("step.tv_rudder", "rudder command total variation (× δmax)", "{:.1f}"),
            ("step.tv_bow", "bow command total variation (× max)", "{:.1f}")]
    fig, axes = plt.subplots(1, len(cols), figsize=(3.2 * len(cols), 2.9))
    for ax, (col, label, _) in zip(axes, cols):
        for c in present:
            part = env[env["controller"] == c]
            med = [float(part.loc[part["U"] == u, col].median()) for u in speeds]
            ax.plot(speeds, med, marker="o", ms=3, label=CONTROLLERS[c])
        ax.set(xlabel="U (m/s)", title=label)
        ax.title.set_fontsize(7.5)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    lines = ["### The actuators over the envelope (median over the six steps at each speed)", ""]
    lines += save(fig, "envelope_actuators", "actuator use over the envelope")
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


def targets_section(env, mc_stats: dict, calm=None) -> list[str]:
    """Issue 17's targets for the recommended controller beside what the campaigns measured."""
    from .bound import minimum_settling_time
    from .paper import S3_SPEED, S3_TURN_RAD, WINDOWS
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
    return lines + ["", "Why the misses are misses, measured, is in \"What limits it\" below.", ""]


def stop_on_target_ratio(step_deg: float, band_deg: float = 1.0) -> float:
    """A rest-to-rest bang-bang that stops on its target enters the band at 2 sqrt(S) - sqrt(2 b)
    (in units of sqrt(m33 / tau)); the bound may stop at the band's far edge instead and brake inside
    the band, 2 sqrt(S + b) - 2 sqrt(b). Their ratio is what stopping on the target costs by itself."""
    S, b = step_deg, band_deg
    return (2 * math.sqrt(S) - math.sqrt(2 * b)) / (2 * math.sqrt(S + b) - 2 * math.sqrt(b))


def authority(r, U: float):
    """The plant's own tau_max(U) in each Monte Carlo row (its drawn scales of N_uud, b0, alpha)."""
    nominal = VehicleModel()
    b_r = nominal.b_rudder(U) * r["N_uud_scale"].to_numpy()
    b_b = nominal.b0 * r["b0_scale"].to_numpy() * np.exp(-nominal.alpha * r["alpha_scale"].to_numpy() * U * U)
    return b_r * nominal.delta_max + b_b * nominal.u_bow_max


def path_band_entry(step_deg: float, U: float, params) -> float:
    """When the planned path (no closed loop) enters the 1° band of its target."""
    from components.models.planner import plan
    rows = plan(math.radians(step_deg), params, U)
    outside = [t for t, psi, _, _ in rows if abs(psi - math.radians(step_deg)) > math.radians(1.0)]
    return outside[-1] if outside else 0.0


def best_planner():
    """The planner's parameters of the recommended controller, as its scenario file sets them."""
    import json
    from components.models.planner import PlannerParameters
    doc = json.loads(nominal_system(BEST).read_text())
    ref = next(c for c in doc["components"] if c["name"] == "reference")["parameters"]
    return PlannerParameters(**{k: v for k, v in ref.items() if k in ("authority_margin", "jerk_margin")})


def limits_section(env, out: Path) -> list[str]:
    """What keeps the recommended controller from its targets: the physics or the controller, measured."""
    from dataclasses import replace
    part = env[env["controller"] == BEST]
    if not len(part):
        return []
    chosen = best_planner()
    free = replace(chosen, authority_margin=1.0, jerk_margin=1.0)
    path = np.array([path_band_entry(r.step_deg, r.U, chosen) / r.bound_s for r in part.itertuples()])
    ideal = np.array([path_band_entry(r.step_deg, r.U, free) / r.bound_s for r in part.itertuples()])
    aim = np.array([stop_on_target_ratio(r.step_deg) for r in part.itertuples()])
    loop = part["ratio"].to_numpy(dtype=float)
    lines = ["### What limits it", "",
             f"- **Stopping on the target, and the margins: the controller's choice, not the physics.** The bound "
             f"may stop anywhere in the band, so it brakes inside it and ends at the band's far edge; a turn that stops "
             f"on its target enters the band later by itself: for an ideal double integrator by "
             f"{aim.min():.3f}-{aim.max():.3f} × (median {np.median(aim):.3f}; the most for the 10° steps). The planned "
             f"path alone, before any closed loop, enters the band at a median {np.median(path):.3f} × the bound "
             f"(worst {path.max():.3f}) with its margins k_a = {chosen.authority_margin:g}, k_j = {chosen.jerk_margin:g}; "
             f"with none (k_a = k_j = 1) it would be {np.median(ideal):.3f} × (the rest: stopping on the target and the "
             f"actuators' lag that the bound models). The closed loop adds a median {np.median(loop / path):.3f} ×. "
             "Stopping on the target itself costs little: the bound of a turn that never passes its target and "
             "ends at rest on it (`python -m auv_study bound --stop-on-target`) is 1.022 × the band bound for 90° at "
             "0.4 m/s and 1.020 × at 0.8 m/s. Most of the gap is the uniform margins: k_j above 0.6 was measured to "
             "overshoot the small steps (32 % on 10° at 1.6 m/s with k_j = 0.8), k_a above 0.95 leaves the SMC "
             "nothing for the disturbance; margins chosen per manoeuvre are the way on.", ""]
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


def margin_section(out: Path, save, plt) -> list[str]:
    """The box grown until the controllers fail, beside where the plant's authority falls below A_d."""
    import json
    found = {c: rows(out, "margin", c) for c in RUNS["margin"]}
    found = {c: r for c, r in found.items() if r is not None and len(r)}
    if not found:
        return []
    doc = json.loads(campaign_file("margin", next(iter(found))).read_text())
    levels = doc["factors"]["growth"]["values"]
    lines = ["## The margin: the box grown until something fails", "",
             f"`ssp/campaigns/margin-<controller>.json`: scenario 3 with the six plant scales drawn in ±(30 + 20 g) % "
             f"and A_d in [0, 2 + 2 g] N·m, for g = {', '.join(f'{g:g}' for g in levels)} (±30 % and 2 N·m is the "
             f"Monte Carlo's box, ±50 % and 4 N·m the largest), {doc['design']['samples']} Latin-hypercube cases, "
             f"{doc['design']['samples'] // len(levels)} per level. Physics-limited: the plant's own τmax(U) at "
             "0.4 or 0.8 m/s below A_d.", ""]
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    width = [30 + 20 * g for g in levels]
    table = ["| box (scales ±, A_d max) | " + " | ".join(f"±{w:g} %, {2 + 2 * g:g} N·m" for w, g in zip(width, levels)) + " |",
             "| --- |" + " ---: |" * len(levels)]
    physics = None
    for c, r in found.items():
        scales = {n: 1 + (0.3 + 0.2 * r["growth"]) * r[f"u_{n}"] for n in ("N_uud", "b0", "alpha")}
        frame = r.assign(N_uud_scale=scales["N_uud"], b0_scale=scales["b0"], alpha_scale=scales["alpha"],
                         A_d=(2 + 2 * r["growth"]) * r["a_d"])
        weak = np.minimum(authority(frame, 0.4), authority(frame, 0.8)) < frame["A_d"].to_numpy()
        bad = failed(r).to_numpy()
        share = [float(bad[r["growth"] == g].mean()) for g in levels]
        ax.plot(width, [100 * x for x in share], marker="o", label=f"{CONTROLLERS[c]} fails")
        table.append(f"| {CONTROLLERS[c]}: cases that fail | " +
                     " | ".join(f"{int(bad[r['growth'] == g].sum())} of {int((r['growth'] == g).sum())}" for g in levels) + " |")
        table.append(f"| {CONTROLLERS[c]}: failures not physics-limited | " +
                     " | ".join(str(int((bad & ~weak)[r['growth'] == g].sum())) for g in levels) + " |")
        physics = [float(weak[r["growth"] == g].mean()) for g in levels]
        first = next((w for w, x in zip(width, share) if x > 0), None)
        lines.append(f"- {CONTROLLERS[c]}: the first failures at ±{first:g} %" if first is not None
                     else f"- {CONTROLLERS[c]}: no failure up to ±{width[-1]:g} % and {2 + 2 * levels[-1]:g} N·m")
    table.append("| τmax(U) < A_d (physics-limited) | " + " | ".join(f"{100 * x:.0f} %" for x in physics) + " |")
    ax.plot(width, [100 * x for x in physics], "k--", label="τmax(U) < A_d (physics)")
    ax.set(xlabel="box: scales ± (%), A_d up to 2 + 2 g N·m", ylabel="cases (%)",
           title="where the first failures appear as the box grows")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    lines += [""] + save(fig, "margin", "failures as the box grows") + table + [""]
    return lines


def uncertainty_section(out: Path, present, save, plt, figures: Path, stats: dict) -> list[str]:
    from orchestrator.campaigns.sensitivity import rank_correlations, sobol_indices
    import json
    lines = ["## Model uncertainty", ""]
    loaded = {}
    for c in present:
        r = rows(out, "uncertainty", c)
        if r is not None and len(r):
            loaded[c] = r.sort_values("index").reset_index(drop=True)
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
        settled = turn[np.isfinite(turn)]
        stats[c] = {"failures": int(fail.sum()), "cases": len(r), "p99": float(q[2]), "nominal": nominal[c].turn_s,
                    "overshoot_p99": float(percentile(r["turn.overshoot_pct"], 99)),
                    "p99_settled": float(percentile(settled, 99)) if len(settled) else math.inf}
        lines.append(f"| {CONTROLLERS[c]} | {int(fail.sum())} of {len(r)} | {_f(nominal[c].turn_s)} | "
                     + " / ".join(_f(float(x)) for x in q) + f" | {_f(float(q[2]) / nominal[c].turn_s)} | {_f(float(first))} | "
                     f"{_f(float(percentile(r['turn.overshoot_pct'], 99)), '{:.1f}')} | "
                     f"{_f(float(r['turn.steady_p2p_deg'].median()))} / {_f(float(r['turn.steady_p2p_deg'].quantile(0.99)))} |")
    lines.append("")
    # histograms
    cols = [("turn.settling_1deg_s", "turn settling (s)"), ("first.settling_1deg_s", "first step settling (s)"),
            ("turn.overshoot_pct", "turn overshoot (%)"), ("turn.steady_p2p_deg", "steady ripple p-p (°)")]
    fig, axes = plt.subplots(1, len(cols), figsize=(3.4 * len(cols), 2.9))
    for ax, (col, label) in zip(axes, cols):
        for c, r in loaded.items():
            v = r[col].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            ax.hist(v, bins=40, histtype="step", label=CONTROLLERS[c])
        ax.set(xlabel=label, ylabel="cases")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    lines += save(fig, "uncertainty_histograms", "Monte Carlo histograms")
    # failure maps over the disturbance (the factors the failures sit in) and the rudder's authority
    fig, axes = plt.subplots(2, len(loaded), figsize=(3.2 * len(loaded), 5.6), squeeze=False)
    for k, (c, r) in enumerate(loaded.items()):
        bad = failed(r).to_numpy()
        for row, y in enumerate(("T_d", "N_uud_scale")):
            ax = axes[row][k]
            ax.scatter(r.loc[~bad, "A_d"], r.loc[~bad, y], s=3, c="#1f77b4", alpha=0.4, label="settles")
            ax.scatter(r.loc[bad, "A_d"], r.loc[bad, y], s=5, c="#d62728", label="fails")
            ax.set(xlabel="A_d (N·m)", ylabel=y, title=f"{CONTROLLERS[c]}: {int(bad.sum())} fail" if row == 0 else None)
            ax.title.set_fontsize(8)
    axes[0][0].legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    lines += ["Where the cases fail (red), over the disturbance's amplitude and period and the rudder's "
              "effectiveness:", ""]
    lines += save(fig, "uncertainty_failures", "Monte Carlo failure maps")
    # sensitivity
    lines += ["### What drives the worst cases", "",
              "Total Sobol' indices S_T of the turn's settling time (SALib, ± the 95 % bootstrap half-width; S1 too "
              "in the csv files beside the figures; a case that never settles counts at the longest settling time "
              "observed), and Spearman's rank correlation with the factor. The metric is bimodal (settled, or "
              "never), so 128 base points leave wide intervals: the ranking, three factors well above the rest, "
              "is firmer than the values.", ""]
    fig, ax = plt.subplots(figsize=(8.5, 3.0))
    width = 0.8 / len(loaded)
    table_rows = []
    for k, (c, r) in enumerate(loaded.items()):
        try:
            s = sobol_indices(doc["design"], factors, r, "turn.settling_1deg_s")
        except ValueError as err:
            lines += [f"{CONTROLLERS[c]}: {err}", ""]
            continue
        rho = rank_correlations(r, factors, "turn.settling_1deg_s")
        st = [s["indices"][f]["ST"] for f in factors]
        ax.bar(np.arange(len(factors)) + k * width, st, width, label=CONTROLLERS[c])
        ranked = sorted(factors, key=lambda f: -s["indices"][f]["ST"])
        table_rows.append(f"| {CONTROLLERS[c]} | " + ", ".join(
            f"{f} {s['indices'][f]['ST']:.2f} ± {s['indices'][f]['ST_conf']:.2f} (ρ {rho[f]:+.2f})" for f in ranked[:4]) +
            (f" | {s['replaced']} |"))
        with (figures / f"sobol_{c}.csv").open("w") as fcsv:
            fcsv.write("factor,S1,S1_conf,ST,ST_conf,spearman\n")
            for f in factors:
                i = s["indices"][f]
                fcsv.write(f"{f},{i['S1']:.4f},{i['S1_conf']:.4f},{i['ST']:.4f},{i['ST_conf']:.4f},{rho[f]:.4f}\n")
    ax.set_xticks(np.arange(len(factors)) + 0.4 - width / 2, factors, fontsize=7, rotation=20)
    ax.set(ylabel="total Sobol' index S_T", title="turn settling time: sensitivity to each factor")
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3, axis="y")
    sensitivity_figure = save(fig, "uncertainty_sensitivity", "Sobol indices")
    lines += sensitivity_figure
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


def main_run(args) -> int:
    out = Path(args.output)
    if not args.report_only:
        try:
            run(out, workers=args.workers, scheduler=args.scheduler,
                controllers=tuple(args.controllers or CONTROLLERS), progress=sys.stderr.isatty())
        except Exception as err:
            print(f"failed: {type(err).__name__}: {err}", file=sys.stderr)
            return 1
    try:
        path = write(out, Path(args.doc))
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {path} and its figures")
    return 0
