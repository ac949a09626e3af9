"""The paper's figure set from run logs: heading and reference, heading error, rudder and bow
thruster with their limits, sliding variable. Several runs of one scenario are overlaid."""
from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from orchestrator.records.logs import metadata, read_channels
from components.models.physics import ssa

from .metrics import RECOMMENDED_LABEL, controller_label, speed_change_time

DEG = 180.0 / math.pi
COLORS = {"SMC-CA": "#1f77b4", "SMC rudder-only": "#2ca02c", "PID-CA": "#d62728",
          "SMC-CA (paper gains)": "#9467bd", "SMC-CA + reference model": "#ff7f0e",
          "SMC-CA + planned reference": "#8c564b", RECOMMENDED_LABEL: "#17becf"}
FIGURES = ("heading", "error", "actuators", "sliding")


class Run:
    def __init__(self, path: Path):
        self.path = Path(path)
        self.meta = metadata(self.path)
        self.data = {k: {f: np.asarray(v) for f, v in cols.items()} for k, cols in read_channels(self.path).items()}
        self.name = self.meta.get("run", {}).get("name", self.path.stem)
        self.scenario = self.name.split("_")[0]
        self.label = controller_label(self.meta)
        self.color = COLORS.get(self.label)

    def limits(self) -> tuple[float, float]:
        p = self.meta.get("parameters/plant", {})
        return float(p.get("delta_max", math.radians(30))), float(p.get("u_bow_max", 1.0))

    def speed_change(self) -> tuple[float, float, float] | None:
        """(time, speed before, speed after) of the commanded speed's change, or None."""
        ref = self.data["/reference"]
        t = speed_change_time(ref["t"], ref["U_cmd"])
        if not math.isfinite(t):
            return None
        return t, float(ref["U_cmd"][0]), float(ref["U_cmd"][-1])


def _mark_speed(ax, runs, label: bool) -> None:
    change = next((r.speed_change() for r in runs if r.speed_change() is not None), None)
    if change is not None:
        t, before, after = change
        ax.axvline(t, color="0.4", ls=":", lw=1)
        if label:  # at the top, on a white box: clear of the curves and of the limit lines
            ax.annotate(f"speed {before:g} → {after:g} m/s", (t, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(4, -11), textcoords="offset points", fontsize=8, color="0.3",
                        bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none"))


def plot_scenario(runs: list[Run], out_dir: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenario = runs[0].scenario
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, kind):
        path = out_dir / f"{scenario}_{kind}.png"
        # One legend below the axes, out of the way of the curves.
        handles, labels = fig.axes[0].get_legend_handles_labels()
        for ax in fig.axes:
            if ax.get_legend() is not None:
                ax.get_legend().remove()
        fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0.06 + 0.035 * ((len(labels) - 1) // 4), 1, 1))
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    # Heading against reference
    fig, ax = plt.subplots(figsize=(8, 4))
    ref = runs[0].data["/reference"]
    ax.plot(ref["t"], ref["psi_d"] * DEG, color="k", ls="--", lw=1.2, label="reference ψd")
    for r in runs:
        ax.plot(r.data["/plant"]["t"], r.data["/plant"]["psi"] * DEG, color=r.color, lw=1.4, label=r.label)
    _mark_speed(ax, runs, True)
    ax.set(xlabel="time (s)", ylabel="heading ψ (deg)", title=f"{scenario}: heading")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    save(fig, "heading")

    # Heading error
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for r in runs:
        e = ssa(r.data["/plant"]["psi"] - r.data["/reference"]["psi_d"]) * DEG
        ax.plot(r.data["/plant"]["t"], e, color=r.color, lw=1.2, label=r.label)
    ax.axhspan(-1, 1, color="0.85", alpha=0.6, lw=0, label="±1° band")
    _mark_speed(ax, runs, True)
    ax.set(xlabel="time (s)", ylabel="error e = ssa(ψ − ψd) (deg)", title=f"{scenario}: heading error")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    save(fig, "error")

    # Rudder and bow thruster with their limits
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    delta_max, bow_max = runs[0].limits()
    for r in runs:
        p = r.data["/plant"]
        ax1.plot(p["t"], p["delta"] * DEG, color=r.color, lw=1.1, label=r.label)
        ax2.plot(p["t"], p["u_bow"], color=r.color, lw=1.1, label=r.label)
    for ax, lim, unit in ((ax1, delta_max * DEG, "rudder angle δ (deg)"),
                          (ax2, bow_max, "bow thruster u_bow\n(normalised, ±1: full thrust)")):
        ax.axhline(lim, color="k", ls="--", lw=0.8)
        ax.axhline(-lim, color="k", ls="--", lw=0.8)
        ax.set_ylim(-1.35 * lim, 1.35 * lim)  # room above the limit for the speed's label
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        _mark_speed(ax, runs, ax is ax1)
    ax1.set_title(f"{scenario}: actuators (dashed: limits)")
    ax2.set_xlabel("time (s)")
    ax1.legend(loc="best", fontsize=8)
    save(fig, "actuators")

    # Sliding variable (SMC runs only)
    smc = [r for r in runs if "s" in r.data.get("/controller", {})]
    if smc:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for r in smc:
            c = r.data["/controller"]
            ax.plot(c["t"], c["s"], color=r.color, lw=1.1, label=r.label)
        _mark_speed(ax, runs, True)
        ax.set(xlabel="time (s)", ylabel="sliding variable s (rad/s)", title=f"{scenario}: sliding variable")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        save(fig, "sliding")
    return written


def plot(paths: list[Path], out_dir: Path, group: str | None = None) -> list[Path]:
    """Figures per scenario (the run name up to its first '_'), or all runs as one ``group``."""
    groups: dict[str, list[Run]] = defaultdict(list)
    for path in paths:
        run = Run(path)
        if group:
            run.scenario = group
        groups[run.scenario].append(run)
    written = []
    for runs in groups.values():
        written += plot_scenario(runs, Path(out_dir))
    return written
