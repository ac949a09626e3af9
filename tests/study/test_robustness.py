"""The study's claims (docs/robustness.md) on small versions of the shipped campaigns: the same
files, fewer cells or cases, run through the same campaign machinery on two Dask workers."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auv_study import envelope_bounds, robustness
from orchestrator import campaigns

SPEEDS, STEPS = [0.2, 1.6], [10, 90]
NEVER = math.inf  # a settling time that never happened: the heading did not hold the band
OVERSHOOT_PCT = robustness.TARGETS["envelope_overshoot_pct"]  # 2 %, in every cell of the envelope


def small_campaign(tmp, kind: str, controller: str, **changes):
    """The shipped campaign file with ``changes`` applied, written where the test can run it."""
    path = robustness.campaign_file(kind, controller)
    doc = json.loads(path.read_text())
    doc["system"] = str((path.parent / doc["system"]).resolve())
    doc.update(changes)
    small = tmp / f"{kind}-{controller}.json"
    small.write_text(json.dumps(doc))
    return campaigns.load(small)


@pytest.fixture(scope="module")
def envelope(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("envelope")
    factors = {"U": {"values": SPEEDS}, "step_deg": {"values": STEPS}}
    rows = {}
    for c in ("smc-ca", "smc-rudder", "pid-ca", "smc-ca-planned", "best"):
        campaign = small_campaign(tmp, "envelope", c, factors=factors)
        campaigns.run(campaign, tmp / c, workers=2, progress=False, announce=lambda *_: None)
        rows[c] = campaigns.read_rows(tmp / c).set_index(["U", "step_deg"])
    step_time = robustness.envelope_grid()[2]
    bounds = {(r["U"], r["step_deg"]): r["bound_s"] for r in envelope_bounds.compute(SPEEDS, STEPS, step_time)}
    return rows, bounds


def settle(rows, c, U, step=90):
    return float(rows[c].loc[(U, step), "step.settling_1deg_s"])


def test_allocation_matters_at_low_speed_and_stops_mattering_at_high_speed(envelope):
    rows, _ = envelope
    # 0.2 m/s: the rudder has 1/64 of its 1.6 m/s authority and the bow thruster almost all of its own.
    # SMC-CA settles; the rudder alone takes more than twice as long, or never holds the band (NEVER
    # is larger than any finite multiple, so the comparison is the claim in both cases)
    ca = settle(rows, "smc-ca", 0.2)
    assert math.isfinite(ca), "SMC-CA must settle at 0.2 m/s"
    assert settle(rows, "smc-rudder", 0.2) > 2.0 * ca
    # 1.6 m/s: the bow thruster is gone, both are the rudder alone: equal within 5 %, both finite
    ca, rudder = settle(rows, "smc-ca", 1.6), settle(rows, "smc-rudder", 1.6)
    assert math.isfinite(ca) and math.isfinite(rudder)
    assert abs(rudder / ca - 1.0) < 0.05, rudder / ca


def test_no_controller_beats_the_bound_and_the_recommended_one_stays_near_it(envelope):
    rows, bounds = envelope
    for (U, step), bound in bounds.items():
        assert math.isfinite(bound), (U, step)
        for c in rows:
            # a controller that never holds the band (PID) cannot beat the bound: NEVER > bound
            assert settle(rows, c, U, step) >= bound, (c, U, step)
        for c, claim in (("smc-ca-planned", "envelope_worst_ratio"), ("best", "best_envelope_worst_ratio")):
            t = settle(rows, c, U, step)
            assert math.isfinite(t), (c, U, step)
            assert t <= robustness.CLAIMS[claim] * bound, (c, U, step, t / bound)
            assert t < settle(rows, "smc-ca", U, step), (c, U, step)  # SMC-CA's is finite here (below)
        # the recommended controller's overshoot stays within 2 % in every cell (the planned
        # reference alone overshoots small steps by up to 6 %: the boundary layer's ripple)
        assert rows["best"].loc[(U, step), "step.overshoot_pct"] <= OVERSHOOT_PCT, (U, step)
        assert math.isfinite(settle(rows, "smc-ca", U, step)), (U, step)
    # the grid holds the planned reference's worst cell (10 deg at 1.6 m/s, docs/robustness.md),
    # where its claim is tightest
    assert (1.6, 10) in bounds


def test_pid_never_holds_the_one_degree_band(envelope):
    rows, _ = envelope
    for U in SPEEDS:
        cell = rows["pid-ca"].loc[(U, 90)]
        assert cell["step.settling_1deg_s"] == NEVER and cell["step.band_held"] == 0.0, U
        assert cell["step.steady_p2p_deg"] > 2.0, U  # its ripple is wider than the band


@pytest.fixture(scope="module")
def uncertainty(tmp_path_factory):
    """Six random cases of the Monte Carlo, its disturbance amplitude kept to [0, 1] N.m (the
    failures of the full campaign all have more)."""
    tmp = tmp_path_factory.mktemp("uncertainty")
    factors = json.loads(robustness.campaign_file("uncertainty", "smc-ca").read_text())["factors"]
    factors["A_d"] = {"low": 0.0, "high": 1.0}
    out = {}
    for c in ("smc-ca", "smc-ca-planned", robustness.BEST):  # the recommended controller too
        campaign = small_campaign(tmp, "uncertainty", c, factors=factors,
                                  design={"type": "random", "samples": 6, "seed": 5})
        campaigns.run(campaign, tmp / c, workers=2, progress=False, announce=lambda *_: None)
        out[c] = campaigns.read_rows(tmp / c).sort_values("index").reset_index(drop=True)
    return out


def test_below_one_newton_metre_of_disturbance_no_controller_fails(uncertainty):
    assert set(uncertainty) == {"smc-ca", "smc-ca-planned", robustness.BEST}
    for c, r in uncertainty.items():
        assert len(r) == 6 and (r["status"] == "ok").all(), c
        assert not robustness.failed(r).any(), c


def test_the_planned_reference_wins_unless_the_vehicle_is_heavier_than_its_model_and_the_governor_fixes_it(tmp_path):
    # The path asks for 90 % of the nominal authority: a lighter hull follows it with room to spare,
    # a 25 % heavier one cannot (it needs 1.25 x the moment for the same acceleration) and overshoots;
    # the recommended controller's governor slows the path until the hull keeps up.
    doc = json.loads(robustness.campaign_file("uncertainty", "smc-ca").read_text())
    factors = {f: {"values": [1.0]} for f in doc["factors"] if f.endswith("_scale")}
    factors.update(m33_scale={"values": [0.85, 1.25]}, A_d={"values": [1.0]}, T_d={"values": [8.0]},
                   phase_d={"values": [0.0]})
    turn = {}
    for c in ("smc-ca", "smc-ca-planned", "best"):
        campaign = small_campaign(tmp_path, "uncertainty", c, factors=factors, design={"type": "grid"})
        campaigns.run(campaign, tmp_path / c, workers=2, progress=False, announce=lambda *_: None)
        turn[c] = campaigns.read_rows(tmp_path / c).set_index("m33_scale")
    for c in turn:
        for m in (0.85, 1.25):
            assert math.isfinite(turn[c].loc[m, "turn.settling_1deg_s"]), (c, m)
    light, heavy = turn["smc-ca-planned"].loc[0.85], turn["smc-ca-planned"].loc[1.25]
    assert light["turn.settling_1deg_s"] < 0.85 * turn["smc-ca"].loc[0.85, "turn.settling_1deg_s"]
    assert light["turn.overshoot_pct"] < 2.0
    assert heavy["turn.overshoot_pct"] > 2.0 * turn["smc-ca"].loc[1.25, "turn.overshoot_pct"]
    assert heavy["turn.settling_1deg_s"] > light["turn.settling_1deg_s"] * 1.2
    governed = turn["best"].loc[1.25]
    assert governed["turn.overshoot_pct"] < min(2.0, 0.5 * heavy["turn.overshoot_pct"])
    assert governed["turn.settling_1deg_s"] < heavy["turn.settling_1deg_s"]


def test_the_recommended_controller_holds_the_band_in_the_weak_corners_where_the_papers_law_fails(tmp_path):
    # The box's corners with the least authority (rudder and bow thruster at 0.7 of the model, the
    # bow's decay at 1.3), a hull 30 % lighter or heavier, the largest and slowest disturbance
    # (2 N.m, 16 s), two phases: the boundary layer's ripple is widest here.
    doc = json.loads(robustness.campaign_file("uncertainty", "smc-ca").read_text())
    factors = {f: {"values": [1.0]} for f in doc["factors"] if f.endswith("_scale")}
    factors.update(N_uud_scale={"values": [0.7]}, b0_scale={"values": [0.7]}, alpha_scale={"values": [1.3]},
                   m33_scale={"values": [0.7, 1.3]}, A_d={"values": [2.0]}, T_d={"values": [16.0]},
                   phase_d={"values": [0.0, math.pi]})
    rows = {}
    for c in ("smc-ca", "best"):
        campaign = small_campaign(tmp_path, "uncertainty", c, factors=factors, design={"type": "grid"})
        campaigns.run(campaign, tmp_path / c, workers=2, progress=False, announce=lambda *_: None)
        rows[c] = campaigns.read_rows(tmp_path / c)
    best = rows["best"]
    assert len(best) == 4 and (best["status"] == "ok").all()
    assert not robustness.failed(best).any(), best[["m33_scale", "phase_d", "turn.steady_p2p_deg"]]
    assert (best["turn.steady_p2p_deg"] <= 2.0).all() and (best["turn.overshoot_pct"] <= 5.0).all()
    # the same corners defeat the paper's law: its ripple is wider than the band
    assert robustness.failed(rows["smc-ca"]).any()
    assert rows["smc-ca"]["turn.steady_p2p_deg"].max() > 2.0


def test_sobol_indices_of_an_analytic_function_from_a_saltelli_design():
    # Y = x1 + 2 x2 on U[0, 1]^3: Var = 1/12 + 4/12, so S1 = ST = 0.2, 0.8, 0 (additive)
    import pandas as pd
    from orchestrator.campaigns import design
    from orchestrator.campaigns.sensitivity import rank_correlations, sobol_indices
    spec = {"type": "saltelli", "samples": 1024, "seed": 3}
    factors = design.factors({n: {"low": 0.0, "high": 1.0} for n in ("x1", "x2", "x3")})
    cases = design.cases(factors, spec)
    assert len(cases) == 1024 * 5
    rows = pd.DataFrame(cases)
    rows["index"] = range(len(rows))
    rows["y"] = rows["x1"] + 2 * rows["x2"]
    s = sobol_indices(spec, ["x1", "x2", "x3"], rows, "y")["indices"]
    for f, expected in (("x1", 0.2), ("x2", 0.8), ("x3", 0.0)):
        assert s[f]["S1"] == pytest.approx(expected, abs=0.03), f
        assert s[f]["ST"] == pytest.approx(expected, abs=0.03), f
    rho = rank_correlations(rows, ["x1", "x2", "x3"], "y")
    assert rho["x2"] > rho["x1"] > 0.2 and abs(rho["x3"]) < 0.05
    # every Saltelli row is a uniform draw: its mean and variance are the uniform's
    assert np.mean(rows["x1"]) == pytest.approx(0.5, abs=0.01)
    assert np.var(rows["x3"]) == pytest.approx(1 / 12, abs=0.005)


def test_the_command_refuses_what_it_cannot_do(tmp_path, capsys):
    from auv_study.__main__ import main
    assert main(["robustness", "--report-only", "-o", str(tmp_path / "empty"), "--doc", str(tmp_path / "r.md")]) == 2
    assert "no envelope results" in capsys.readouterr().err
    assert not (tmp_path / "empty").exists()  # refused without making the folder
    assert main(["robustness", "--controllers", "lqr", "-o", str(tmp_path)]) == 2
    assert "valid are smc-ca" in capsys.readouterr().err


# Issue 30's targets for the recommended controller over the documented box: no failure, turn
# settling p99 at most 1.5 x the nominal turn, turn overshoot p99 at most 3 %. On 48 cases a p99 is
# their largest value, so the test asks what the targets imply for 48 draws instead: a share of at
# most 1 % above a p99 makes 3 or more of 48 above it a 1.4 % event (binomial), so at most 2 may be.
P99_SLOW, P99_OVERSHOOT_PCT = robustness.TARGETS["mc_p99_over_nominal"], robustness.TARGETS["mc_overshoot_p99_pct"]
ABOVE_P99_OF_48 = 2


def small_monte_carlo(tmp, set_more=None):
    """48 seeded Latin-hypercube cases of the documented box (plant scales in [0.7, 1.3], A_d up to
    2 N.m, T_d in [4, 16] s, any phase) for the recommended controller, with ``set_more`` applied."""
    doc = json.loads(robustness.campaign_file("uncertainty", robustness.BEST).read_text())
    tmp.mkdir(parents=True, exist_ok=True)
    campaign = small_campaign(tmp, "uncertainty", robustness.BEST, design={"type": "lhs", "samples": 48, "seed": 30},
                              set={**doc["set"], **(set_more or {})})
    campaigns.run(campaign, tmp / "mc", workers=2, progress=False, announce=lambda *_: None)
    return campaigns.read_rows(tmp / "mc").sort_values("index").reset_index(drop=True)


def measured(r) -> dict:
    nominal = robustness.nominal_case(robustness.BEST).turn_s
    turn = r["turn.settling_1deg_s"].to_numpy(dtype=float)
    return {"cases": len(r), "failures": int(robustness.failed(r).sum()),
            "slower than 1.5 x nominal": int((~(turn <= P99_SLOW * nominal)).sum()),
            "overshoot above 3 %": int((r["turn.overshoot_pct"] > P99_OVERSHOOT_PCT).sum())}


def within(m: dict) -> bool:
    return m["cases"] == 48 and m["failures"] == 0 and m["slower than 1.5 x nominal"] <= ABOVE_P99_OF_48 \
        and m["overshoot above 3 %"] <= ABOVE_P99_OF_48


def test_a_small_monte_carlo_re_measures_the_recommended_controller_s_targets(tmp_path):
    """Not the page's text: the targets measured again on 48 cases of the box. And each claimed
    ingredient matters: without the observer or the governor the same cases miss a target (the
    mutations the claims must catch; braking with all of the authority is caught by the envelope's
    tightest cells below)."""
    m = measured(small_monte_carlo(tmp_path / "as-is"))
    assert within(m), m
    for name, change in (("observer off", {"controller.observer_bandwidth": 0.0}),
                         ("governor off", {"reference.governor_gain": 0.0})):
        broken = measured(small_monte_carlo(tmp_path / name.replace(" ", "-"), change))
        assert not within(broken), (name, broken)


# The envelope's cells where the recommended controller's claims are tightest (docs/robustness.md):
# the 10 deg step at 0.4 m/s, the envelope's largest overshoot; the 10 deg step at 0.6 m/s, the one
# braking with all of the authority in every turn overshoots most; the 10 deg step at 1.6 m/s, its
# worst ratio.
TIGHTEST = [(0.4, 10), (0.6, 10), (1.6, 10)]


def test_the_envelope_s_tightest_cells_stay_within_the_claims(tmp_path):
    """Each holds the band within the claimed worst ratio, 1.15 x its bound, with at most 2 %
    overshoot. Braking with all of the authority in the turns that are all slew too
    (disturbance_bound = 0) overshoots the 10 deg step at 0.6 m/s by 3.1 % and at 0.4 m/s by
    2.5 %: the mutation these cells catch (docs/robustness.md, "Braking with the disturbance in
    hand", "The reserve per manoeuvre")."""
    step_time = robustness.envelope_grid()[2]
    for U, step in TIGHTEST:
        bound = envelope_bounds.compute([U], [step], step_time)[0]["bound_s"]
        campaign = small_campaign(tmp_path, "envelope", robustness.BEST,
                                  factors={"U": {"values": [U]}, "step_deg": {"values": [step]}})
        campaigns.run(campaign, tmp_path / f"run-{U}-{step}", workers=1, progress=False, announce=lambda *_: None)
        row = campaigns.read_rows(tmp_path / f"run-{U}-{step}").iloc[0]
        ratio = float(row["step.settling_1deg_s"]) / bound
        assert row["step.band_held"] == 1.0, (U, step)
        assert ratio <= robustness.CLAIMS["best_envelope_worst_ratio"], (U, step, ratio)
        assert row["step.overshoot_pct"] <= OVERSHOOT_PCT, (U, step, row["step.overshoot_pct"])


def phase_cell(tmp, U: float, step: float, phase: float, set_more=None):
    """One cell of the envelope at four phases (the step one disturbance period in), run as shipped
    with ``set_more`` applied: its metrics."""
    doc = json.loads(robustness.campaign_file("envelope-phases", robustness.BEST).read_text())
    name = "-".join(f"{x:g}" for x in (U, step, phase)) + ("-changed" if set_more else "")
    (tmp / name).mkdir(parents=True)
    campaign = small_campaign(tmp / name, "envelope-phases", robustness.BEST, set={**doc["set"], **(set_more or {})},
                              factors={"U": {"values": [U]}, "step_deg": {"values": [step]},
                                       "phase_d": {"values": [phase]}})
    campaigns.run(campaign, tmp / name / "run", workers=1, progress=False, announce=lambda *_: None)
    return campaigns.read_rows(tmp / name / "run").iloc[0]


def test_at_another_phase_of_the_disturbance_the_small_slow_step_keeps_its_overshoot(tmp_path):
    """The 20 deg step at 0.3 m/s at phase 3 pi / 2, after the observer has settled: the disturbance
    holds back the turn's speed-up and pushes during its braking. The governor slows the path's
    clock from the first lag, so the step holds the band within 2 % overshoot; a governor that
    waits for 0.5 deg of lag lets the SMC turn the lag into rate, and it overshoots by more than 4 %
    (docs/robustness.md, "The far half of the band")."""
    U, step, phase = 0.3, 20.0, 1.5 * math.pi
    row = phase_cell(tmp_path, U, step, phase)
    assert row["step.band_held"] == 1.0
    assert row["step.overshoot_pct"] <= OVERSHOOT_PCT, row["step.overshoot_pct"]
    waits = phase_cell(tmp_path, U, step, phase, {"reference.governor_deadband": math.radians(0.5)})
    assert waits["step.overshoot_pct"] > 2.0 * OVERSHOOT_PCT, waits["step.overshoot_pct"]
