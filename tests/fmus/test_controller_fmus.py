"""SMC.fmu and PID.fmu against their control laws written out here (docs/physics-corrections.md), wrap included."""
from __future__ import annotations

import math
import random

import pytest


M33, N_UR, N_RR, B0, ALPHA = 50.0, -7.0, -49.0, 14.0, 4.0
N_UUD = 0.5 * 1026.0 * 1.8 ** 3 * 0.00505  # 0.5 rho L^3 N_prime_delta = 15.109 kg/rad
DELTA_MAX = math.radians(30)


def tau_max(U):
    return N_UUD * U ** 2 * DELTA_MAX + B0 * math.exp(-ALPHA * U ** 2)


def wrap(a):
    """[-pi, pi) by a different route than the code's modulo: atan2, then move +pi to -pi."""
    w = math.atan2(math.sin(a), math.cos(a))
    return -math.pi if w >= math.pi else w


def smc_law(psi, r, U, psi_d, psi_d_dot, psi_d_ddot, lam, K, phi, switch):
    e = wrap(psi - psi_d)
    e_dot = r - psi_d_dot
    s = e_dot + lam * e
    d33 = -N_UR * U - N_RR * abs(r)
    x = s / phi
    sw = {"sign": math.copysign(1.0, x) if x else 0.0, "sat": max(-1.0, min(1.0, x)),
          "tanh": math.tanh(x)}[switch]
    return M33 * (psi_d_ddot - lam * e_dot) + d33 * r - K * sw, s, e


@pytest.mark.parametrize("switching", ["sign", "sat", "tanh"])
@pytest.mark.parametrize("schedule", ["constant", "tau_max"])
def test_smc_moment_matches_the_corrected_law_on_random_states(fmu, switching, schedule):
    lam, K, K_factor, phi = 1.3, 2.5, 1.4, 0.1
    smc = fmu("SMC", **{"lambda": lam, "K": K, "K_factor": K_factor, "phi": phi,
                        "switching": switching, "gain_schedule": schedule})
    rng = random.Random(7)
    for _ in range(200):
        x = dict(psi=rng.uniform(-4, 4), r=rng.uniform(-0.5, 0.5), U=rng.uniform(0.2, 1.0),
                 psi_d=rng.uniform(-4, 4), psi_d_dot=rng.uniform(-0.2, 0.2),
                 psi_d_ddot=rng.uniform(-0.1, 0.1))
        smc.step(0.01, **x)
        gain = K if schedule == "constant" else K_factor * tau_max(x["U"])
        tau, s, e = smc_law(**x, lam=lam, K=gain, phi=phi, switch=switching)
        assert smc.get("tau_c") == pytest.approx(tau, rel=1e-12, abs=1e-12)
        assert smc.get("s") == pytest.approx(s, rel=1e-12, abs=1e-12)
        assert smc.get("e") == pytest.approx(e, abs=1e-12)
        assert smc.get("tau_eq") + smc.get("tau_sw") == pytest.approx(tau, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("psi_deg, psi_d_deg, e_deg", [
    (179.0, -179.0, -2.0), (-179.0, 179.0, 2.0), (350.0, 10.0, -20.0), (-720.0 + 5.0, 0.0, 5.0),
])
def test_smc_heading_error_is_wrapped_the_short_way(fmu, psi_deg, psi_d_deg, e_deg):
    smc = fmu("SMC", gain_schedule="constant", K=1.0, phi=0.1)
    smc.step(0.01, psi=math.radians(psi_deg), psi_d=math.radians(psi_d_deg), r=0.0, U=0.4)
    assert math.degrees(smc.get("e")) == pytest.approx(e_deg, abs=1e-9)
    # Across the wrap, the moment turns the vehicle the short way (towards negative e: positive tau).
    assert math.copysign(1, smc.get("tau_c")) == -math.copysign(1, e_deg)


def test_smc_nominal_model_is_its_own(fmu):
    # The controller's m33_hat differs from the plant's: only the equivalent part scales with it.
    a = fmu("SMC", m33_hat=50.0, gain_schedule="constant", K=0.0001)
    b = fmu("SMC", m33_hat=25.0, gain_schedule="constant", K=0.0001)
    x = dict(psi=0.0, r=0.1, U=0.4, psi_d=0.2, psi_d_dot=0.0, psi_d_ddot=0.05)
    a.step(0.01, **x)
    b.step(0.01, **x)
    lam, e_dot = 1.0, 0.1
    assert a.get("tau_eq") - b.get("tau_eq") == pytest.approx(25.0 * (0.05 - lam * e_dot), rel=1e-12)


def test_pid_integral_grows_linearly_under_a_constant_error(fmu):
    pid = fmu("PID", Kp=20.0, Ki=1.5, Kd=8.0)
    e = math.radians(-2.0)  # psi below psi_d: a positive moment, well inside the authority
    h = 0.01
    for k in range(1, 301):
        pid.step(h, psi=0.0, psi_d=-e, r=0.0, U=0.4)
        # The demand at step k uses the integral of the k - 1 steps before it.
        assert pid.get("tau_c") == pytest.approx(-(20.0 * e + 1.5 * e * h * (k - 1)), rel=1e-9)
    assert pid.get("integral") == pytest.approx(e * 3.0, rel=1e-9)


def test_pid_derivative_acts_on_the_rate_error(fmu):
    pid = fmu("PID", Kp=0.0, Ki=0.0, Kd=8.0)
    pid.step(0.01, psi=0.0, psi_d=0.0, r=0.05, psi_d_dot=0.02, U=0.4)
    assert pid.get("tau_c") == pytest.approx(-8.0 * 0.03, rel=1e-12)


def test_pid_anti_windup_holds_the_integrator_while_the_demand_is_beyond_authority(fmu):
    pid = fmu("PID", Kp=20.0, Ki=1.5, Kd=0.0)
    # 60 deg of error asks 20 * 1.05 = 21 N.m, beyond the 8.65 N.m available at 0.4 m/s.
    for _ in range(500):
        pid.step(0.01, psi=0.0, psi_d=math.radians(60), r=0.0, U=0.4)
    assert pid.get("windup_hold") is True
    assert pid.get("integral") == pytest.approx(0.0, abs=1e-12)
    # Inside the authority the integrator runs again.
    for _ in range(100):
        pid.step(0.01, psi=0.0, psi_d=math.radians(5), r=0.0, U=0.4)
    assert pid.get("windup_hold") is False
    assert pid.get("integral") == pytest.approx(-math.radians(5) * 1.0, rel=0.02)


def test_pid_integral_state_is_clamped_to_the_authority(fmu):
    pid = fmu("PID", Kp=0.0, Ki=1.5, Kd=0.0)
    for _ in range(3000):  # 30 s of 5 deg error would integrate to 2.6 rad.s
        pid.step(0.01, psi=0.0, psi_d=math.radians(5), r=0.0, U=0.4)
    assert abs(pid.get("tau_i")) <= tau_max(0.4) * (1 + 1e-9)


def steady_heading_error(observer_bandwidth):
    """Scenario 1 with a constant disturbance (period 1e6 s, phase 90°) and the nominal plant: the
    controller's steady error and estimate at 35 s, the speed still 0.4 m/s."""
    import numpy as np
    import orchestrator
    from fmu_harness import ROOT
    result = orchestrator.simulate(ROOT / "ssp" / "scenario1.json", stop_time=36.0, parameters={
        "plant.A_d": 1.5, "plant.T_d": 1e6, "plant.phase_d": math.pi / 2,
        "controller.observer_bandwidth": observer_bandwidth})
    k = int(np.searchsorted(result.time, 35.0))
    return float(result["controller.e"][k]), float(result["controller.d_hat"][k])


def test_the_boundary_layer_leaves_the_analytic_steady_error_and_the_observer_removes_it():
    # Inside the layer m33 s_dot = -(K/phi) s + d, so at rest s = phi d / K and e = s / lambda, with
    # K = 1.4 tau_max_hat(0.4) (the defaults), lambda = 1, phi = 0.1
    expected = 0.1 * 1.5 / (1.4 * tau_max(0.4) * 1.0)
    e, d_hat = steady_heading_error(0.0)
    assert e == pytest.approx(expected, rel=0.01) and d_hat == 0.0
    # with the observer (nominal model = plant here) the estimate is the disturbance, the error gone
    e, d_hat = steady_heading_error(3.0)
    assert d_hat == pytest.approx(1.5, rel=0.01)
    assert abs(e) < 0.01 * expected


def test_the_controller_reads_only_what_a_vehicle_measures():
    # Its inputs are the measurements and the reference; nothing of the plant's truth (parameters,
    # the disturbance) is an input, and the recommended systems connect nothing else to it.
    import json
    from fmpy import read_model_description
    from fmu_harness import FMU_DIR, ROOT
    inputs = {v.name for v in read_model_description(str(FMU_DIR / "SMC.fmu")).modelVariables
              if v.causality == "input"}
    assert inputs == {"psi", "r", "U", "psi_d", "psi_d_dot", "psi_d_ddot"}
    allowed = {"plant.psi", "plant.r", "plant.U", "reference.psi_d", "reference.psi_d_dot", "reference.psi_d_ddot"}
    for name in ("scenario1_best", "scenario2_best", "scenario3_best"):
        doc = json.loads((ROOT / "ssp" / f"{name}.json").read_text())
        feeds = {c["from"] for c in doc["connections"] if c["to"].startswith("controller.")}
        assert feeds <= allowed, (name, feeds - allowed)
    for kind in ("uncertainty", "envelope"):
        doc = json.loads((ROOT / "ssp" / "campaigns" / f"{kind}-best.json").read_text())
        # a campaign varies the plant (the truth) and the scenario; the controller keeps its nominal model
        assert not [t for t in doc["set"] if t.startswith("controller.")], kind


def _recommended_files():
    """Every recommended scenario file and every campaign run on one (ssp/*_best.json)."""
    import json
    from fmu_harness import ROOT
    scenarios = sorted((ROOT / "ssp").glob("*_best.json"))
    names = {p.name for p in scenarios}
    campaigns = [p for p in sorted((ROOT / "ssp" / "campaigns").glob("*.json"))
                 if (p.parent / json.loads(p.read_text())["system"]).resolve().name in names]
    return scenarios, campaigns


def test_no_component_of_the_recommended_controller_is_told_the_plant_s_truth():
    """What the vehicle knows is its nominal model (the FMUs' own start values, "Nominal model: ..."),
    its measurements and its mission. In every recommended scenario file no reference, controller
    or allocator parameter of the nominal model differs from that; every campaign on one sets the
    plant (the truth it varies) and the mission's tables only; and the components other than the
    plant read only the plant's measured outputs."""
    import json
    from fmpy import read_model_description
    from fmu_harness import FMU_DIR
    scenarios, campaigns = _recommended_files()
    assert len(scenarios) == 3 and len(campaigns) >= 4, (scenarios, campaigns)
    measured = {"plant.psi", "plant.r", "plant.U"}
    mission = {"reference.heading_table_deg", "reference.speed_table"}
    for path in scenarios:
        doc = json.loads(path.read_text())
        fmus = {c["name"]: c["fmu"].rsplit("/", 1)[-1] for c in doc["components"]}
        for comp in doc["components"]:
            if comp["name"] == "plant":
                continue
            md = read_model_description(str(FMU_DIR / fmus[comp["name"]]))
            nominal = {v.name: float(v.start) for v in md.modelVariables
                       if (v.description or "").startswith("Nominal model:")}
            assert comp["name"] == "allocator" or nominal, comp["name"]  # (each has one, or the test reads nothing)
            for name, value in comp["parameters"].items():
                if name in nominal:
                    assert float(value) == nominal[name], (path.name, comp["name"], name, value)
        for c in doc["connections"]:
            if c["from"].startswith("plant.") and not c["to"].startswith("plant."):
                assert c["from"] in measured, (path.name, c)
    for path in campaigns:
        doc = json.loads(path.read_text())
        told = [t for t in doc["set"] if not t.startswith("plant.") and t not in mission]
        assert not told, (path.name, told)


def test_integral_smc_in_the_loop_holds_the_band_with_less_ripple_than_the_smc_behind_the_same_path():
    """Scenario 3 behind the planned reference: the integral law settles into the band and keeps the
    ripple under the disturbance smaller than the boundary-layer SMC's (its integral answers the slow
    part of the 1 N.m sine, the SMC's boundary layer leaves phi d / (K lambda))."""
    from fmu_harness import ROOT
    from orchestrator import load, simulate
    from auv_study.metrics import result_metrics
    ssp = ROOT / "ssp"
    integral = result_metrics(simulate(load(ssp / "scenario3_integral_smc.json"), output=None), window=(30.0, 80.0))
    smc = result_metrics(simulate(load(ssp / "scenario3_planned.json"), output=None), window=(30.0, 80.0))
    assert integral.band_held == 1.0 and integral.overshoot_pct < 2.0
    assert integral.steady_p2p_deg < 0.8 * smc.steady_p2p_deg
