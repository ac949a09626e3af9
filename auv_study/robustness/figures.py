"""The study's figures, drawn from the results (results.py); each function draws one and hands it
to ``save``, which writes it and returns its markdown lines."""
from __future__ import annotations

import numpy as np

from .campaigns import CONTROLLERS
from .results import failed


def heatmaps(env, present, speeds, steps, column, title, save, plt, stem, fmt="{:.2f}", vmax=None, cmap="viridis",
             labels=CONTROLLERS, by="controller"):
    n = len(present)
    fig, axes = plt.subplots(1, n, figsize=(3.7 * n, 3.8), squeeze=False)
    for ax, c in zip(axes[0], present):
        part = env[env[by] == c]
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
        ax.set(xlabel="U (m/s)", ylabel="step (deg)" if c == present[0] else None, title=labels.get(c, c))
        ax.title.set_fontsize(8)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
    fig.suptitle(title, fontsize=9)
    return save(fig, stem, title)


def actuators(env, present, speeds, cols, save, plt) -> list[str]:
    """Per speed, the median over the steps of each column, one line per controller."""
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
    return save(fig, "envelope_actuators", "actuator use over the envelope")


def margin(found: dict, width, physics, save, plt) -> list[str]:
    """The share of failing cases as the box grows, per controller, beside the physics-limited share."""
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    for c, m in found.items():
        ax.plot(width, [100 * x for x in m.fail_share], marker="o", label=f"{CONTROLLERS[c]} fails")
    ax.plot(width, [100 * x for x in physics], "k--", label="τmax(U) < A_d (physics)")
    ax.set(xlabel="box: scales ± (%), A_d up to 2 + 2 g N·m", ylabel="cases (%)",
           title="where the first failures appear as the box grows")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save(fig, "margin", "failures as the box grows")


def histograms(loaded: dict, save, plt, labels=CONTROLLERS, stem="uncertainty_histograms") -> list[str]:
    cols = [("turn.settling_1deg_s", "turn settling (s)"), ("first.settling_1deg_s", "first step settling (s)"),
            ("turn.overshoot_pct", "turn overshoot (%)"), ("turn.steady_p2p_deg", "steady ripple p-p (°)")]
    fig, axes = plt.subplots(1, len(cols), figsize=(3.4 * len(cols), 2.9))
    for ax, (col, label) in zip(axes, cols):
        for c, r in loaded.items():
            v = r[col].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            ax.hist(v, bins=40, histtype="step", label=labels.get(c, c))
        ax.set(xlabel=label, ylabel="cases")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    return save(fig, stem, "Monte Carlo histograms")


def failure_maps(loaded: dict, save, plt) -> list[str]:
    """Where the cases fail, over the disturbance's amplitude and period and the rudder's effectiveness."""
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
    return save(fig, "uncertainty_failures", "Monte Carlo failure maps")


def sensitivity(found: dict, factors: list, save, plt) -> list[str]:
    """Total Sobol' indices of the turn's settling time per factor, one bar per controller."""
    fig, ax = plt.subplots(figsize=(8.5, 3.0))
    width = 0.8 / len(found)
    for k, (c, got) in enumerate(found.items()):
        if isinstance(got, str):
            continue
        s, _ = got
        ax.bar(np.arange(len(factors)) + k * width, [s["indices"][f]["ST"] for f in factors], width,
               label=CONTROLLERS[c])
    ax.set_xticks(np.arange(len(factors)) + 0.4 - width / 2, factors, fontsize=7, rotation=20)
    ax.set(ylabel="total Sobol' index S_T", title="turn settling time: sensitivity to each factor")
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3, axis="y")
    return save(fig, "uncertainty_sensitivity", "Sobol indices")
