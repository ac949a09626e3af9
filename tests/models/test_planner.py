"""The planned reference (components/models/planner.py): against the bang-bang solution, against its own
limits checked from the path alone, and through Reference.fmu."""
from __future__ import annotations

import math

import numpy as np
import pytest

from components.models.physics import VehicleModel
from components.models.planner import HOLDING, SLEW_ONLY, PlannedPath, PlannerParameters, jerk_margin, plan
from fmu_harness import FmuUnderTest, fmu_path

STEP = math.radians(90.0)


def path_arrays(distance, params, U):
    rows = np.array(plan(distance, params, U))
    return rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]


def test_without_damping_and_with_fast_actuators_the_path_is_the_bang_bang_turn():
    v = VehicleModel(N_ur=0.0, N_rr=0.0, delta_rate_max=1e4, u_bow_rate_max=1e4)
    for margin in (1.0, 0.8):
        p = PlannerParameters(authority_margin=margin, jerk_margin=1.0, model=v)
        t, psi, r, a = path_arrays(STEP, p, 0.4)
        expected = 2.0 * math.sqrt(v.m33 * STEP / (margin * v.tau_max(0.4)))
        assert t[-1] == pytest.approx(expected, rel=0.01), margin
        assert psi[-1] == pytest.approx(STEP, abs=1e-9) and abs(r[-1]) < 1e-9


def test_with_a_disturbance_bound_the_path_brakes_with_the_authority_that_leaves_it_in_hand():
    # undamped, fast actuators: the turn speeds up at a1 = tau_max / m33 and brakes at
    # a2 = (tau_max - D) / m33; rest to rest over S its peak rate is sqrt(2 S a1 a2 / (a1 + a2))
    v = VehicleModel(N_ur=0.0, N_rr=0.0, delta_rate_max=1e4, u_bow_rate_max=1e4)
    U, bound = 0.4, 2.0
    p = PlannerParameters(authority_margin=1.0, jerk_margin=1.0, disturbance_bound=bound, model=v)
    t, psi, r, a = path_arrays(STEP, p, U)
    a1, a2 = v.tau_max(U) / v.m33, (v.tau_max(U) - bound) / v.m33
    peak = math.sqrt(2.0 * STEP * a1 * a2 / (a1 + a2))
    assert t[-1] == pytest.approx(peak / a1 + peak / a2, rel=0.01)
    assert np.max(r) == pytest.approx(peak, rel=0.01)
    assert np.max(a) == pytest.approx(a1, rel=1e-6) and np.min(a) == pytest.approx(-a2, rel=1e-6)
    assert psi[-1] == pytest.approx(STEP, abs=1e-9) and abs(r[-1]) < 1e-9
    # a bound below what the authority margin leaves changes nothing; one at the authority brakes at the floor
    assert plan(STEP, PlannerParameters(authority_margin=0.9, disturbance_bound=0.05 * v.tau_max(U)), U) \
        == plan(STEP, PlannerParameters(authority_margin=0.9), U)
    huge = PlannerParameters(authority_margin=1.0, jerk_margin=1.0, disturbance_bound=1e3, model=v)
    assert np.min(path_arrays(STEP, huge, U)[3]) == pytest.approx(-0.25 * a1, rel=1e-6)


def path_brake(distance, params, U):
    """The largest braking moment the path asks, damping included (as path_slew reads the rows)."""
    m = params.model
    t, psi, r, a = path_arrays(distance, params, U)
    moment = m.m33 * a + np.array([m.d33(U, x) * x for x in r])
    return -np.min(moment[:-2])


def test_a_turn_that_holds_the_authority_keeps_only_its_share_of_the_disturbance_reserve():
    # undamped, fast actuators: every turn holds the authority, and with share 0 the turn is the
    # symmetric bang-bang, 2 sqrt(m33 S / tau), whatever the bound; with share 0.5 it brakes at
    # (tau - D / 2) / m33, the asymmetric turn of the test above
    fast = VehicleModel(N_ur=0.0, N_rr=0.0, delta_rate_max=1e4, u_bow_rate_max=1e4)
    U, bound = 0.4, 2.0
    tau = fast.tau_max(U)
    none = PlannerParameters(authority_margin=1.0, jerk_margin=1.0, disturbance_bound=bound, disturbance_share_long=0.0,
                             model=fast)
    t, psi, r, a = path_arrays(STEP, none, U)
    assert t[-1] == pytest.approx(2.0 * math.sqrt(fast.m33 * STEP / tau), rel=0.01)
    half = PlannerParameters(authority_margin=1.0, jerk_margin=1.0, disturbance_bound=bound, disturbance_share_long=0.5,
                             model=fast)
    t, psi, r, a = path_arrays(STEP, half, U)
    a1, a2 = tau / fast.m33, (tau - 0.5 * bound) / fast.m33
    peak = math.sqrt(2.0 * STEP * a1 * a2 / (a1 + a2))
    assert t[-1] == pytest.approx(peak / a1 + peak / a2, rel=0.01) and np.min(a) == pytest.approx(-a2, rel=1e-6)
    # the nominal actuators: a 10 deg turn at 0.4 m/s is all slew (under SLEW_ONLY slew times, the
    # jerk margin's test) and keeps all of the reserve, a 90 deg one holds the authority and keeps
    # none, a 25 deg one (between SLEW_ONLY and HOLDING) keeps the share its slew times give, linearly
    p = PlannerParameters(authority_margin=1.0, jerk_margin=0.9, disturbance_bound=1.0, disturbance_share_long=0.0)
    m = p.model
    tau, full = m.tau_max(U), m.b_rudder(U) * m.delta_rate_max + m.b_bow(U) * m.u_bow_rate_max
    assert path_brake(math.radians(10), p, U) == pytest.approx(tau - 1.0, rel=0.01)
    assert path_brake(STEP, p, U) == pytest.approx(tau, rel=0.01)
    slew_times = 2.0 * math.sqrt(m.m33 * math.radians(25) / tau) / (tau / full)
    assert SLEW_ONLY < slew_times < HOLDING
    keeps = 1.0 - (slew_times - SLEW_ONLY) / (HOLDING - SLEW_ONLY)
    assert path_brake(math.radians(25), p, U) == pytest.approx(tau - keeps, rel=0.01)
    # share 1 (the default): every turn keeps all of it, the planner before the share
    assert plan(STEP, PlannerParameters(disturbance_bound=1.0), U) == \
        plan(STEP, PlannerParameters(disturbance_bound=1.0, disturbance_share_long=1.0), U)
    assert path_brake(STEP, PlannerParameters(authority_margin=1.0, jerk_margin=0.9, disturbance_bound=1.0), U) \
        == pytest.approx(tau - 1.0, rel=0.01)


def test_a_path_that_stops_past_the_target_is_two_bang_bang_turns_out_and_back():
    # undamped, fast actuators: out by S + c in 2 sqrt(m33 (S + c) / tau), back by c in 2 sqrt(m33 c / tau)
    v = VehicleModel(N_ur=0.0, N_rr=0.0, delta_rate_max=1e4, u_bow_rate_max=1e4)
    U, past = 0.4, math.radians(0.5)
    p = PlannerParameters(authority_margin=1.0, jerk_margin=1.0, stop_past_target=past, model=v)
    t, psi, r, a = path_arrays(STEP, p, U)
    out, back = (2.0 * math.sqrt(v.m33 * x / v.tau_max(U)) for x in (STEP + past, past))
    k = int(np.argmax(psi))
    assert psi[k] == pytest.approx(STEP + past, abs=1e-9) and t[k] == pytest.approx(out, rel=0.01)
    assert t[-1] - t[k] == pytest.approx(back, abs=0.02)
    assert np.all(np.diff(psi[:k + 1]) >= -1e-12) and np.all(np.diff(psi[k:]) <= 1e-12)  # out, then back
    assert psi[-1] == pytest.approx(STEP, abs=1e-9) and abs(r[-1]) < 1e-9
    assert PlannedPath(0.0, STEP, plan(STEP, p, U)).at(t[-1] + 1.0) == (STEP, 0.0, 0.0)
    # a small step stops past by its share only: 1 % of 10 deg, not 0.5 deg
    small = math.radians(10.0)
    assert np.max(path_arrays(small, p, U)[1]) == pytest.approx(1.01 * small, abs=1e-9)


@pytest.mark.parametrize("U, step_deg", [(0.2, 170), (0.4, 90), (0.8, 45), (1.6, 10)])
def test_the_path_keeps_its_moment_and_slew_limits_and_stops_on_the_target(U, step_deg):
    p = PlannerParameters()
    m = p.model
    t, psi, r, a = path_arrays(math.radians(step_deg), p, U)
    # the moment the path needs, damping included, from its own acceleration and rate
    moment = m.m33 * a + np.array([m.d33(U, x) * x for x in r])
    tau = p.authority_margin * m.tau_max(U)
    slew = p.jerk_margin * (m.b_rudder(U) * m.delta_rate_max + m.b_bow(U) * m.u_bow_rate_max)
    assert np.max(np.abs(moment)) <= tau * (1 + 1e-9)
    jumps = np.abs(np.diff(moment))  # row k holds the moment over the step from t[k] to t[k + 1]
    assert np.max(jumps[:-1] / np.diff(t)[1:]) <= slew * 1.02
    assert jumps[-1] <= 0.15 * tau  # at rest a little before the moment is back to zero
    assert np.all(np.diff(psi) >= -1e-12)                    # no overshoot, no turning back
    assert psi[-1] == pytest.approx(math.radians(step_deg), abs=1e-9) and r[-1] == 0.0
    # the path uses the authority: the moment reaches the limit unless the turn is too short
    assert np.max(moment) >= 0.5 * tau


def test_a_longer_turn_takes_longer_and_a_negative_one_is_the_mirror_image():
    p = PlannerParameters()
    ends = [plan(math.radians(s), p, 0.4)[-1][0] for s in (10, 20, 45, 90, 135, 170)]
    assert all(x < y for x, y in zip(ends, ends[1:]))
    left, right = PlannedPath(0.0, -STEP, plan(-STEP, p, 0.4)), PlannedPath(0.0, STEP, plan(STEP, p, 0.4))
    for time in (0.5, 2.0, 4.0):
        assert left.at(time)[0] == pytest.approx(-right.at(time)[0])


def test_reference_fmu_follows_the_planned_turn_and_replans_when_the_target_moves():
    ref = FmuUnderTest(fmu_path("Reference"), heading_table_deg="0 0; 1 90; 20 45", speed_table="0 0.4",
                       use_reference_model=True, reference_model="planned")
    ref.initialize()
    rows = ref.run(40.0, 0.01, ("psi_d", "psi_d_dot", "psi_d_ddot"))
    ref.close()
    t = np.array([r["t"] for r in rows])
    psi = np.array([r["psi_d"] for r in rows])
    rate = np.array([r["psi_d_dot"] for r in rows])
    assert np.degrees(psi[t < 1.0]).max() == 0.0
    assert math.degrees(psi[np.searchsorted(t, 19.9)]) == pytest.approx(90.0, abs=1e-6)
    assert math.degrees(psi[-1]) == pytest.approx(45.0, abs=1e-6)
    # psi_d_dot integrates to psi_d (trapezoids)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * (rate[1:] + rate[:-1]))])
    assert np.max(np.abs(integral - psi)) < 2e-3
    # the planned turn's duration, as planned on its own
    moving = t[(t > 1.0) & (t < 20.0) & (np.abs(psi - STEP) > 1e-9)]
    assert moving[-1] - 1.0 == pytest.approx(plan(STEP, PlannerParameters(), 0.4)[-1][0], abs=0.02)


def test_the_path_starts_at_the_step_its_target_changes():
    """The target moves at 1 s; the outputs at 1 s + k h are the path planned on its own at k h:
    at rest at 1 s, not one step into the turn (issue 30)."""
    ref = FmuUnderTest(fmu_path("Reference"), heading_table_deg="0 0; 1 90", speed_table="0 0.4",
                       use_reference_model=True, reference_model="planned")
    ref.initialize()
    rows = ref.run(3.0, 0.01, ("psi_d", "psi_d_dot"))
    ref.close()
    path = PlannedPath(0.0, STEP, plan(STEP, PlannerParameters(), 0.4))
    at_change = next(r for r in rows if abs(r["t"] - 1.0) < 1e-9)
    assert at_change["psi_d"] == 0.0 and at_change["psi_d_dot"] == 0.0
    for r in rows:
        if r["t"] >= 1.0 - 1e-9:
            psi, rate, _ = path.at(r["t"] - 1.0)
            assert r["psi_d"] == pytest.approx(psi, abs=1e-9) and r["psi_d_dot"] == pytest.approx(rate, abs=1e-9), r["t"]


def path_slew(distance, params, U):
    """The largest slew of the moment the path asks, damping included (row k holds the moment over
    the step from t[k] to t[k + 1]; the last two rows, the partial step to rest and rest, are left out)."""
    m = params.model
    t, psi, r, a = path_arrays(distance, params, U)
    moment = m.m33 * a + np.array([m.d33(U, x) * x for x in r])
    return np.max(np.abs(np.diff(moment))[:-2] / np.diff(t)[1:-1])


def test_a_turn_that_is_all_slew_keeps_the_short_jerk_margin_and_a_long_one_takes_the_long_one():
    p = PlannerParameters(jerk_margin=0.6, jerk_margin_long=0.9)
    m, U = p.model, 0.4
    full = m.b_rudder(U) * m.delta_rate_max + m.b_bow(U) * m.u_bow_rate_max
    moment = p.authority_margin * m.tau_max(U)

    def slew_times(step_deg):  # the turn's bang-bang time over the time its moment takes to slew
        return 2.0 * math.sqrt(m.m33 * math.radians(step_deg) / moment) / (moment / full)
    assert slew_times(10) < SLEW_ONLY < slew_times(20) < HOLDING < slew_times(90)
    assert path_slew(math.radians(10), p, U) == pytest.approx(0.6 * full, rel=0.02)
    assert path_slew(math.radians(90), p, U) == pytest.approx(0.9 * full, rel=0.02)
    between = 0.6 + 0.3 * (slew_times(20) - SLEW_ONLY) / (HOLDING - SLEW_ONLY)
    assert jerk_margin(p, math.radians(20), U) == pytest.approx(between, rel=1e-12)
    assert path_slew(math.radians(20), p, U) == pytest.approx(between * full, rel=0.02)
    # jerk_margin_long = 0: every turn takes jerk_margin, the path of the uniform planner
    uniform = PlannerParameters(jerk_margin=0.6)
    assert plan(STEP, uniform, U) == plan(STEP, PlannerParameters(jerk_margin=0.6, jerk_margin_long=0.0), U)
    assert path_slew(STEP, uniform, U) == pytest.approx(0.6 * full, rel=0.02)


def run_governed(lag_rad: float, gain: float = 10.0, steps: int = 600, h: float = 0.01):
    """The planned reference with its governor, fed a measured heading that lags the path by a
    constant ``lag_rad``: the outputs and the open-loop path's own values at the path's clock."""
    from components.models.reference import PlannedReference
    params = PlannerParameters(governor_gain=gain)
    ref = PlannedReference(params, 0.0, 0.4)
    out = []
    for k in range(steps):
        behind = (ref.path.at(ref.clock)[0] if ref.path else 0.0) - lag_rad   # what the governor compares
        psi_d, rate, accel = ref.step(k * h, h, STEP, 0.4, behind)
        ahead = ref.path.at(ref.clock + ref.rate * ref.lead)[2]  # the feed-forward leads by the actuators' lag
        out.append((psi_d, rate, accel, ref.path.at(ref.clock)[1], ahead, ref.rate))
    return np.array(out), params


def test_the_governor_leaves_a_followed_path_alone_and_slows_it_by_the_lag():
    # followed within the dead band: exactly the open-loop path at the same clock
    within, params = run_governed(0.5 * PlannerParameters().governor_deadband)
    assert np.all(within[:, 5] == 1.0)
    # a lag of 3 deg: the clock rate settles at 1 - k (lag - deadband), the outputs are the path at
    # that rate: rate c P', acceleration c^2 P'' (c constant, so no c_dot term)
    lag = math.radians(3.0)
    out, params = run_governed(lag)
    c = 1.0 - params.governor_gain * (lag - params.governor_deadband)
    late = out[-100:]
    assert late[:, 5] == pytest.approx(c, abs=1e-6)
    assert late[:, 1] == pytest.approx(c * late[:, 3], rel=1e-6)
    assert late[:, 2] == pytest.approx(c * c * late[:, 4], rel=1e-5, abs=1e-8)
    # the clock only slows within a turn: a lag that goes away leaves the rate where it was
    from components.models.reference import PlannedReference
    ref = PlannedReference(PlannerParameters(governor_gain=10.0), 0.0, 0.4)
    for k in range(600):
        on_path = ref.path.at(ref.clock)[0] if ref.path else 0.0
        ref.step(k * 0.01, 0.01, STEP, 0.4, on_path - (lag if k < 500 else 0.0))
        if k == 499:
            slowed = ref.rate
    assert slowed == pytest.approx(c, abs=1e-6) and ref.rate == slowed


def test_without_a_measured_heading_or_gain_the_governed_reference_is_the_open_loop_one():
    from components.models.reference import PlannedReference
    a = PlannedReference(PlannerParameters(), 0.0, 0.4)
    b = PlannedReference(PlannerParameters(governor_gain=10.0), 0.0, 0.4)
    for k in range(800):
        assert a.step(k * 0.01, 0.01, STEP, 0.4) == b.step(k * 0.01, 0.01, STEP, 0.4, None)
