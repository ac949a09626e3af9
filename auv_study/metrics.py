"""Performance metrics of a heading run (docs/physics-corrections.md's definitions), from its log or its
in-memory recording.

The functions on arrays are plain and tested on signals with known answers; ``run_metrics`` reads
a log and applies them over one time window, the same window for every controller.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from components.models.physics import VehicleModel, ssa
from components.models.plant import PlantParameters
from orchestrator.analysis import (DEFAULT_HOLD_S, error_integrals, fraction, holds_band, integral, overshoot,
                                   ripple, rise_time, settling_time, total_variation)

DEG = 180.0 / math.pi
SATURATION_FRACTION = 0.98  # |u| >= 98 % of the limit counts as saturated
BAND_DEG = 1.0              # the heading band of the settling time and of holding the heading
_NOMINAL, _PLANT = VehicleModel(), PlantParameters()


@dataclass
class Metrics:
    name: str
    controller: str
    window: tuple[float, float]
    step_deg: float
    settling_1deg_s: float
    settling_2pct_s: float
    overshoot_pct: float
    rise_time_s: float
    IAE: float
    ISE: float
    ITAE: float
    steady_mean_deg: float
    steady_p2p_deg: float
    band_held: float          # 1.0: in +-1 deg to the end for at least max(hold, T_d) s, so that a whole
                              # disturbance period shows the ripple inside the band; else 0.0
    effort_tau2: float
    effort_rudder: float
    effort_bow: float
    tv_rudder: float
    tv_bow: float
    sat_rudder: float
    sat_bow: float
    rate_sat_rudder: float
    rate_sat_bow: float
    both_saturated: float
    both_commands_saturated: float
    allocation_error: float
    bow_share_before: float
    bow_share_after: float

    def as_dict(self) -> dict:
        return asdict(self)


# The recommended controller's name in every table and legend (docs/robustness.md names it so).
RECOMMENDED_LABEL = "Recommended (observer, governed plan, lag-compensated CA)"


def controller_label(meta: dict) -> str:
    """A legend label from the log's metadata: which controller through which allocator."""
    name = meta.get("run", {}).get("name", "")
    ctrl = meta.get("fmu/controller", {}).get("modelName", "?")
    alloc = meta.get("fmu/allocator", {}).get("modelName", "?")
    from components.registry import BY_NAME
    known = BY_NAME.get(alloc)  # the allocator's suffix, from its registry entry (SMC-CA, SMC rudder-only)
    label = f"{ctrl}{known.label}" if known is not None and known.label else f"{ctrl}+{alloc}"
    if "paper_gains" in name:
        label += " (paper gains)"
    if "refmodel" in name:
        label += " + reference model"
    if "planned" in name:
        label += " + planned reference"
    if name.endswith("_best"):
        label = RECOMMENDED_LABEL
    return label


def bow_share(t, rudder_moment, bow_moment, mask) -> float:
    """Share of the bow thruster in the actuator moment magnitude over the masked samples."""
    t = np.asarray(t)[mask]
    if len(t) < 2:
        return math.nan
    bow = integral(t, np.abs(np.asarray(bow_moment)[mask]))
    rud = integral(t, np.abs(np.asarray(rudder_moment)[mask]))
    return bow / (bow + rud) if bow + rud > 0 else math.nan


def compute(data: dict, meta: dict, window: tuple[float, float] | None = None,
            hold: float = DEFAULT_HOLD_S) -> Metrics:
    """All metrics of one run over ``window`` (s), from its channels and metadata. A settling time
    counts only if the heading then stays in its band for ``hold`` s and to the window's end; the
    steady ripple is the error's peak to peak over the window's last two disturbance periods."""
    plant, ref, alloc = data["/plant"], data["/reference"], data["/allocator"]
    t = np.asarray(plant["t"])
    a, b = window or (float(t[0]), float(t[-1]))
    # [a, b): a reference step at b belongs to the next window; the run's last sample is kept.
    w = (t >= a - 1e-9) & ((t < b - 1e-9) | (b >= t[-1] - 1e-9))
    tw = t[w]
    psi, psi_d = np.asarray(plant["psi"])[w], np.asarray(ref["psi_d"])[w]
    e = ssa(psi - psi_d)
    p = {k: float(v) for k, v in meta.get("parameters/plant", {}).items() if _is_number(v)}
    delta_max, bow_max = p.get("delta_max", _NOMINAL.delta_max), p.get("u_bow_max", _NOMINAL.u_bow_max)
    delta_rate = p.get("delta_rate_max", _NOMINAL.delta_rate_max)
    bow_rate = p.get("u_bow_rate_max", _NOMINAL.u_bow_rate_max)
    period = p.get("T_d", _PLANT.T_d)
    final = psi_d[-1]
    initial = psi[0]
    step = final - initial
    h = float(np.median(np.diff(tw))) if len(tw) > 1 else 0.0

    # Steady state: the last two whole disturbance periods of the window.
    steady = tw >= tw[-1] - 2 * period
    delta, u_bow = np.asarray(plant["delta"])[w], np.asarray(plant["u_bow"])[w]
    delta_cmd, bow_cmd = np.asarray(alloc["delta_cmd"])[w], np.asarray(alloc["u_bow_cmd"])[w]
    rud_m = np.asarray(plant["b_rudder"])[w] * delta
    bow_m = np.asarray(plant["b_bow"])[w] * u_bow
    sat_r = np.abs(delta) >= SATURATION_FRACTION * delta_max
    sat_b = np.abs(u_bow) >= SATURATION_FRACTION * bow_max
    tau_c = np.asarray(alloc["tau_c"])[w]
    speed_change = speed_change_time(ref["t"], ref["U_cmd"])
    ints = error_integrals(tw, e)
    band = math.radians(BAND_DEG)
    settling_1deg = settling_time(tw, psi, final, band, hold)
    ripple_deg = float(np.ptp(e[steady]) * DEG)
    return Metrics(
        name=meta.get("run", {}).get("name", ""), controller=controller_label(meta), window=(a, b),
        step_deg=step * DEG,
        settling_1deg_s=settling_1deg,
        settling_2pct_s=settling_time(tw, psi, final, 0.02 * abs(step), hold) if step else math.nan,
        overshoot_pct=overshoot(psi, initial, final), rise_time_s=rise_time(tw, psi, initial, final) if step else math.nan,
        IAE=ints["IAE"], ISE=ints["ISE"], ITAE=ints["ITAE"],
        steady_mean_deg=float(np.mean(e[steady]) * DEG), steady_p2p_deg=ripple_deg,
        band_held=float(holds_band(settling_time(tw, psi, final, band, max(hold, period)),
                                       ripple(tw, e, period) * DEG, BAND_DEG)),
        effort_tau2=integral(tw, np.asarray(plant["tau_act"])[w] ** 2),
        effort_rudder=integral(tw, (delta / delta_max) ** 2), effort_bow=integral(tw, (u_bow / bow_max) ** 2),
        tv_rudder=total_variation(delta_cmd, delta_max), tv_bow=total_variation(bow_cmd, bow_max),
        sat_rudder=fraction(sat_r), sat_bow=fraction(sat_b),
        rate_sat_rudder=fraction(np.abs(np.diff(delta)) >= SATURATION_FRACTION * delta_rate * h),
        rate_sat_bow=fraction(np.abs(np.diff(u_bow)) >= SATURATION_FRACTION * bow_rate * h),
        both_saturated=fraction(sat_r & sat_b),
        both_commands_saturated=fraction((np.abs(delta_cmd) >= SATURATION_FRACTION * delta_max)
                                         & (np.abs(bow_cmd) >= SATURATION_FRACTION * bow_max)),
        allocation_error=(integral(tw, np.abs(np.asarray(alloc["residual"])[w])) / integral(tw, np.abs(tau_c))
                          if np.any(tau_c) else 0.0),
        bow_share_before=bow_share(tw, rud_m, bow_m, tw < speed_change),
        bow_share_after=bow_share(tw, rud_m, bow_m, tw >= speed_change),
    )


def speed_change_time(t, U_cmd) -> float:
    """Time of the first change of the commanded speed; inf if it never changes."""
    k = np.nonzero(np.abs(np.diff(np.asarray(U_cmd))) > 1e-12)[0]
    return float(np.asarray(t)[k[0] + 1]) if len(k) else math.inf


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def run_metrics(path: Path, window: tuple[float, float] | None = None, hold: float = DEFAULT_HOLD_S) -> Metrics:
    from orchestrator.records.logs import metadata, read_channels
    return compute(read_channels(path), metadata(path), window, hold)


def result_channels(result) -> tuple[dict, dict]:
    """An in-memory ``orchestrator.Result`` as ``compute`` takes it: channels and metadata."""
    data: dict[str, dict] = {}
    for name, values in result.signals.items():
        comp, var = name.split(".", 1)
        data.setdefault(f"/{comp}", {"t": result.time})[var] = values
    meta = {}
    for name, value in result.parameters.items():
        comp, var = name.split(".", 1)
        meta.setdefault(f"parameters/{comp}", {})[var] = value
    return data, meta


def result_metrics(result, window: tuple[float, float] | None = None, hold: float = DEFAULT_HOLD_S) -> Metrics:
    return compute(*result_channels(result), window, hold)


def parse_window(text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"--window {text!r}: expected START:END in seconds, e.g. 30:80") from None
    if not b > a:
        raise ValueError(f"--window {text!r}: END must be after START")
    return a, b


ROWS = [  # (field, heading, format)
    ("settling_1deg_s", "settling 1° (s)", "{:.2f}"), ("settling_2pct_s", "settling 2 % (s)", "{:.2f}"),
    ("overshoot_pct", "overshoot (%)", "{:.1f}"), ("rise_time_s", "rise 10-90 % (s)", "{:.2f}"),
    ("IAE", "IAE (rad·s)", "{:.3f}"), ("ISE", "ISE (rad²·s)", "{:.4f}"), ("ITAE", "ITAE (rad·s²)", "{:.2f}"),
    ("steady_mean_deg", "steady mean e (°)", "{:+.3f}"), ("steady_p2p_deg", "steady ripple p-p (°)", "{:.2f}"),
    ("band_held", "holds ±1° for a disturbance period (1 yes, 0 no)", "{:.0f}"),
    ("effort_tau2", "∫τ² (N²m²s)", "{:.1f}"), ("tv_rudder", "TV rudder cmd (×δmax)", "{:.1f}"),
    ("tv_bow", "TV bow cmd (×max)", "{:.1f}"), ("sat_rudder", "rudder saturated", "{:.0%}"),
    ("sat_bow", "bow saturated", "{:.0%}"), ("both_saturated", "both saturated", "{:.1%}"),
    ("both_commands_saturated", "both commands saturated", "{:.1%}"),
    ("rate_sat_rudder", "rudder rate-limited", "{:.1%}"), ("allocation_error", "allocation error", "{:.1%}"),
    ("bow_share_before", "bow share < 40 s", "{:.0%}"), ("bow_share_after", "bow share ≥ 40 s", "{:.0%}"),
]


def fmt(value, pattern: str) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "never" if value > 0 else "–"
    return pattern.format(value)


STEP_RESPONSE = {"settling_1deg_s", "settling_2pct_s", "overshoot_pct", "rise_time_s",
                 "steady_mean_deg", "steady_p2p_deg", "band_held"}


def table(metrics: list[Metrics], step_response: bool = True) -> str:
    """A markdown table: one column per run. Without ``step_response``, only the rows that mean
    something over a window holding several steps (errors, effort, saturation, allocation)."""
    head = "| metric | " + " | ".join(m.controller for m in metrics) + " |"
    rule = "| --- |" + " ---: |" * len(metrics)
    lines = [head, rule]
    for key, label, pattern in ROWS:
        if not step_response and key in STEP_RESPONSE:
            continue
        lines.append(f"| {label} | " + " | ".join(fmt(getattr(m, key), pattern) for m in metrics) + " |")
    return "\n".join(lines)
