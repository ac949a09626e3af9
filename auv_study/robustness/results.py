"""The study's results as tables and numbers, no plotting: the rows of each campaign, the envelope
against its bounds, the Monte Carlo's failures and statistics, the SMC's guarantee, the nominal
cases, and the planned path's own band entry."""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from components.models.physics import VehicleModel

from .campaigns import BEST, CONTROLLERS, DIVERGED_DEG, ENVELOPES, campaign_file, envelope_bounds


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
    table["stop_ratio"] = table["step.settling_1deg_s"] / table["stop_bound_s"]  # NaN where not computed
    if kind == "envelope" and (out / ENVELOPES["envelope-calm"][1]).is_file():  # the calm bound beside it
        calm = envelope_bounds(out, kind="envelope-calm")[["U", "step_deg", "bound_s"]]
        table = table.merge(calm.rename(columns={"bound_s": "calm_bound_s"}), on=["U", "step_deg"], how="left")
        table["calm_ratio"] = table["step.settling_1deg_s"] / table["calm_bound_s"]
    return table


def phases_table(out: Path):
    """The recommended controller's envelope at four disturbance phases, one row per (phase, U, step),
    with each cell's calm bound (it knows no phase) and settling / that bound; None if not run."""
    r = rows(out, "envelope-phases", BEST)
    if r is None or not (out / ENVELOPES["envelope-calm"][1]).is_file():
        return None
    calm = envelope_bounds(out, kind="envelope-calm")[["U", "step_deg", "bound_s"]]
    table = r.merge(calm.rename(columns={"bound_s": "calm_bound_s"}), on=["U", "step_deg"], how="left")
    table["calm_ratio"] = table["step.settling_1deg_s"] / table["calm_bound_s"]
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
    return nominal_of(nominal_system(controller))


def nominal_of(system) -> Nominal:
    """A scenario 3 system (a path or a System) run with its own parameters: both steps' metrics."""
    import orchestrator
    from ..metrics import result_metrics
    from ..paper import WINDOWS
    result = orchestrator.simulate(system, output=None, build=False)
    first, turn = (0.0, WINDOWS["scenario3"][0]), WINDOWS["scenario3"]
    m1, m2 = result_metrics(result, first), result_metrics(result, turn)
    return Nominal(m1.settling_1deg_s, m2.settling_1deg_s, m2.overshoot_pct)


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


def percentile(values, q):
    """Percentiles in which a never (inf or NaN) counts as the longest: the order statistic at or
    above q, so that an inf is reported as never, not as NaN."""
    v = np.asarray(values, dtype=float)
    return np.percentile(np.where(np.isnan(v), np.inf, v), q, method="higher")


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
    from dataclasses import fields
    from components.models.planner import PlannerParameters
    doc = json.loads(nominal_system(BEST).read_text())
    ref = next(c for c in doc["components"] if c["name"] == "reference")["parameters"]
    names = {f.name for f in fields(PlannerParameters)} - {"model"}  # the model is the nominal one
    return PlannerParameters(**{k: v for k, v in ref.items() if k in names})


def uncertainty_rows(out: Path, controllers) -> dict:
    """controller -> its Monte Carlo rows in index order, for those that have results."""
    loaded = {}
    for c in controllers:
        r = rows(out, "uncertainty", c)
        if r is not None and len(r):
            loaded[c] = r.sort_values("index").reset_index(drop=True)
    return loaded


def monte_carlo_stats(loaded: dict) -> dict:
    """controller -> failures, cases, turn settling p99 (and over the settled ones), the nominal
    turn, the turn overshoot p99: what the targets and the Monte Carlo table report."""
    stats = {}
    for c, r in loaded.items():
        turn = r["turn.settling_1deg_s"].to_numpy(dtype=float)
        settled = turn[np.isfinite(turn)]
        stats[c] = {"failures": int(failed(r).sum()), "cases": len(r), "p99": float(percentile(turn, 99)),
                    "nominal": nominal_case(c).turn_s,
                    "overshoot_p99": float(percentile(r["turn.overshoot_pct"], 99)),
                    "p99_settled": float(percentile(settled, 99)) if len(settled) else math.inf}
    return stats


@dataclass
class Margin:
    """One controller in the growing box: per level of growth, the cases, those that fail, those
    that fail where the plant's own authority is above A_d, and the physics-limited share."""
    cases: list
    failures: list
    not_physics: list
    physics_share: list
    fail_share: list


def margin_results(out: Path, controllers) -> tuple[dict, list, dict]:
    """({controller: Margin}, the growth levels, the first controller's campaign document)."""
    import json
    found = {c: rows(out, "margin", c) for c in controllers}
    found = {c: r for c, r in found.items() if r is not None and len(r)}
    if not found:
        return {}, [], {}
    doc = json.loads(campaign_file("margin", next(iter(found))).read_text())
    levels = doc["factors"]["growth"]["values"]
    results = {}
    for c, r in found.items():
        scales = {n: 1 + (0.3 + 0.2 * r["growth"]) * r[f"u_{n}"] for n in ("N_uud", "b0", "alpha")}
        frame = r.assign(N_uud_scale=scales["N_uud"], b0_scale=scales["b0"], alpha_scale=scales["alpha"],
                         A_d=(2 + 2 * r["growth"]) * r["a_d"])
        weak = np.minimum(authority(frame, 0.4), authority(frame, 0.8)) < frame["A_d"].to_numpy()
        bad = failed(r).to_numpy()
        at = [(r["growth"] == g).to_numpy() for g in levels]
        results[c] = Margin(cases=[int(a.sum()) for a in at], failures=[int(bad[a].sum()) for a in at],
                            not_physics=[int((bad & ~weak)[a].sum()) for a in at],
                            physics_share=[float(weak[a].mean()) for a in at],
                            fail_share=[float(bad[a].mean()) for a in at])
    return results, levels, doc


def sensitivity(loaded: dict, design: dict, factors: list) -> dict:
    """controller -> (Sobol' indices of the turn's settling time, Spearman's rho per factor), or the
    reason they cannot be had (a ValueError's text)."""
    from orchestrator.campaigns.sensitivity import rank_correlations, sobol_indices
    out = {}
    for c, r in loaded.items():
        try:
            out[c] = (sobol_indices(design, factors, r, "turn.settling_1deg_s"),
                      rank_correlations(r, factors, "turn.settling_1deg_s"))
        except ValueError as err:
            out[c] = str(err)
    return out


@dataclass
class Laws:
    """A comparison campaign's rows with the factor that names the law, its levels in the file's
    order, and each level's system (for the nominal case)."""
    factor: str
    label: str
    levels: list
    rows: object
    systems: dict


def laws(out: Path, name: str) -> Laws | None:
    """The results of the comparison campaign ``name`` (campaigns.COMPARISONS), or None."""
    from orchestrator import campaigns
    folder = out / name
    if not (folder / "results.parquet").is_file() and not (folder / "parts").is_dir():
        return None
    campaign = campaigns.load(campaign_file(*name.split("-", 1)), check_cases=False, build=False)
    factor = next(f for f in campaign.factors if f.fills)
    return Laws(factor=factor.name, label=factor.spec.get("label", factor.name), levels=list(factor.values),
                rows=campaigns.read_rows(folder).sort_values("index").reset_index(drop=True),
                systems={level: campaign.systems[f"{factor.name}={level}"] for level in factor.values})


def laws_nominal(compared: Laws) -> dict:
    """level -> its system on the nominal plant: the Monte Carlo's reference point, as nominal_case."""
    return {level: nominal_of(system) for level, system in compared.systems.items()}
