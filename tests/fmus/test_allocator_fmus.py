"""Allocator.fmu against two independent solvers of the same QP, and the rudder-only baseline.

The test rebuilds each step's problem from the FMU's previous outputs and the docs/physics-corrections.md limits,
then solves it with scipy's bounded least squares and with exact active-set enumeration.
"""
from __future__ import annotations

import itertools
import math
import random

import numpy as np
import pytest
from scipy.optimize import lsq_linear


N_UUD = 0.5 * 1026.0 * 1.8 ** 3 * 0.00505  # 0.5 rho L^3 N_prime_delta = 15.109 kg/rad
B0, ALPHA = 14.0, 4.0
DELTA_MAX, DELTA_RATE, BOW_MAX, BOW_RATE = math.radians(30), math.radians(60), 1.0, 2.0
W, QR, QB = 1000.0, 1.0, 1.0


def effectiveness(U):
    """Moment at full deflection of each actuator (N.m)."""
    return np.array([N_UUD * U ** 2 * DELTA_MAX, B0 * math.exp(-ALPHA * U ** 2) * BOW_MAX])


def bounds(prev_u, h):
    prev = np.clip(np.array(prev_u) / [DELTA_MAX, BOW_MAX], -1, 1)
    rate = np.array([DELTA_RATE / DELTA_MAX, BOW_RATE / BOW_MAX]) * h
    return np.maximum(-1, prev - rate), np.minimum(1, prev + rate)


def cost(x, B, tau):
    return W * (B @ x - tau) ** 2 + QR * x[0] ** 2 + QB * x[1] ** 2


def by_lsq_linear(B, tau, lo, hi):
    A = np.vstack([math.sqrt(W) * B, np.diag([math.sqrt(QR), math.sqrt(QB)])])
    b = np.array([math.sqrt(W) * tau, 0.0, 0.0])
    return lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-14).x


def by_enumeration(B, tau, lo, hi):
    """Each variable free, at its lower or at its upper bound: solve, keep the best feasible."""
    H = W * np.outer(B, B) + np.diag([QR, QB])
    g = W * tau * B
    best = None
    for state in itertools.product(("free", "lo", "hi"), repeat=2):
        x = np.array([lo[i] if s == "lo" else hi[i] if s == "hi" else np.nan for i, s in enumerate(state)])
        free = [i for i, s in enumerate(state) if s == "free"]
        fixed = [i for i, s in enumerate(state) if s != "free"]
        if free:
            rhs = g[free] - H[np.ix_(free, fixed)] @ x[fixed] if fixed else g[free]
            x[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        if np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12):
            if best is None or cost(x, B, tau) < cost(best, B, tau):
                best = x
    return best


@pytest.fixture
def allocator(fmu):
    return lambda name="Allocator", **params: fmu(name, **params)


def test_qp_agrees_with_two_independent_solvers_on_1000_random_cases(allocator):
    fmu = allocator()
    rng = random.Random(2024)
    prev = (0.0, 0.0)
    saturated = 0
    for case in range(1000):
        tau = rng.choice([rng.uniform(-2, 2), rng.uniform(-15, 15)])
        U = rng.uniform(0.1, 1.2)
        h = rng.choice([0.01, 0.05, 0.2, 1.0])  # from tight rate boxes to the whole amplitude box
        fmu.step(h, tau_c=tau, U=U)
        lo, hi = bounds(prev, h)
        B = effectiveness(U)
        x = np.array([fmu.get("delta_cmd") / DELTA_MAX, fmu.get("u_bow_cmd") / BOW_MAX])
        x_ls, x_en = by_lsq_linear(B, tau, lo, hi), by_enumeration(B, tau, lo, hi)
        assert np.allclose(x_ls, x_en, atol=1e-7), case
        assert np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9), case
        assert np.allclose(x, x_en, atol=1e-5), (case, x, x_en)
        assert cost(x, B, tau) <= cost(x_en, B, tau) * (1 + 1e-6) + 1e-9, case
        assert fmu.get("solver_status") == 1
        assert fmu.get("residual") == pytest.approx(tau - B @ x, abs=1e-6)
        assert fmu.get("tau_alloc") == pytest.approx(B @ x, abs=1e-6)
        saturated += bool(np.any(np.isclose(x, lo) | np.isclose(x, hi)))
        prev = (fmu.get("delta_cmd"), fmu.get("u_bow_cmd"))
    assert saturated > 300  # the cases exercise the bounds, not only the interior


def _settle(fmu, tau, U, steps=400):
    for _ in range(steps):
        fmu.step(0.01, tau_c=tau, U=U)
    return fmu.get("delta_cmd"), fmu.get("u_bow_cmd")


@pytest.mark.parametrize("U, low, high", [(0.4, 0.96, 0.98), (0.8, 0.0, 0.10)])
def test_bow_share_depends_on_speed(allocator, U, low, high):
    delta, u_bow = _settle(allocator(), 0.5, U)
    rudder = N_UUD * U ** 2 * delta
    bow = B0 * math.exp(-ALPHA * U ** 2) * u_bow
    share = abs(bow) / (abs(bow) + abs(rudder))
    assert low <= share <= high
    assert rudder + bow == pytest.approx(0.5, rel=1e-3)  # attainable: allocated almost exactly


def test_unattainable_moment_gets_the_largest_moment_of_the_right_sign(allocator):
    delta, u_bow = _settle(allocator(), -30.0, 0.4)
    assert delta == pytest.approx(-DELTA_MAX, abs=1e-6)
    assert u_bow == pytest.approx(-BOW_MAX, abs=1e-6)


def test_commands_respect_the_rate_limits(allocator):
    fmu = allocator()
    prev = (0.0, 0.0)
    for k in range(200):
        fmu.step(0.01, tau_c=8.0 if (k // 50) % 2 == 0 else -8.0, U=0.4)
        now = (fmu.get("delta_cmd"), fmu.get("u_bow_cmd"))
        assert abs(now[0] - prev[0]) <= DELTA_RATE * 0.01 * (1 + 1e-6)
        assert abs(now[1] - prev[1]) <= BOW_RATE * 0.01 * (1 + 1e-6)
        prev = now


def test_previous_command_outside_the_amplitude_box_still_gives_a_feasible_problem(allocator):
    fmu = allocator(delta0=1.0, u_bow0=-3.0)  # beyond both limits
    fmu.step(0.01, tau_c=0.0, U=0.4)
    assert abs(fmu.get("delta_cmd")) <= DELTA_MAX + 1e-12
    assert abs(fmu.get("u_bow_cmd")) <= BOW_MAX + 1e-12
    assert fmu.get("solver_status") == 1


def test_rudder_only_puts_everything_on_the_rudder(allocator):
    fmu = allocator("RudderAllocator")
    for _ in range(100):
        fmu.step(0.01, tau_c=0.2, U=0.8)
    b = N_UUD * 0.8 ** 2
    assert fmu.get("delta_cmd") == pytest.approx(0.2 / b, rel=1e-9)
    assert fmu.get("u_bow_cmd") == 0.0
    assert fmu.get("residual") == pytest.approx(0.0, abs=1e-12)


def test_rudder_only_saturates_and_reports_the_residual(allocator):
    fmu = allocator("RudderAllocator")
    prev = 0.0
    for _ in range(100):
        fmu.step(0.01, tau_c=-5.0, U=0.4)
        assert abs(fmu.get("delta_cmd") - prev) <= DELTA_RATE * 0.01 * (1 + 1e-9)
        prev = fmu.get("delta_cmd")
    assert prev == pytest.approx(-DELTA_MAX)
    assert fmu.get("residual") == pytest.approx(-5.0 + N_UUD * 0.16 * DELTA_MAX, rel=1e-9)


# --- lag compensation: the QP allocates the actuators' positions at the end of the step -------------
T_DELTA, T_BOW = 0.1, 0.2  # the plant's lags (docs/physics-corrections.md), the allocator's nominal ones


def lagged_actuators(position, command, h):
    """The plant's actuators over h, integrated on their own by scipy: x' = sat((sat(c) - x) / T, rate)."""
    from scipy.integrate import solve_ivp
    limits = np.array([DELTA_MAX, BOW_MAX])
    rates, lags = np.array([DELTA_RATE, BOW_RATE]), np.array([T_DELTA, T_BOW])
    c = np.clip(command, -limits, limits)
    sol = solve_ivp(lambda t, x: np.clip((c - x) / lags, -rates, rates), (0.0, h), position,
                    max_step=h / 40, rtol=1e-10, atol=1e-12)
    return sol.y[:, -1]


def moment_of(position, U):
    return float(effectiveness(U) @ (position / [DELTA_MAX, BOW_MAX]))


def run_into_lagged_actuators(fmu, taus, U, h=0.01):
    """Each step's tau_c into the FMU, its commands into the actuators: (tau_c, tau_alloc, moment)
    rows, and the actuators' positions before each step."""
    position, rows, positions = np.zeros(2), [], []
    for tau in taus:
        positions.append(position)
        fmu.step(h, tau_c=tau, U=U)
        position = lagged_actuators(position, np.array([fmu.get("delta_cmd"), fmu.get("u_bow_cmd")]), h)
        rows.append((tau, fmu.get("tau_alloc"), moment_of(position, U)))
    return np.array(rows), positions


def fastest_time_to(target, position, U):
    """The physical limit: both actuators commanded all the way towards the target's side from
    ``position``, the first time (s) their moment reaches ``target`` (scipy, a terminal event)."""
    from scipy.integrate import solve_ivp
    limits = np.array([DELTA_MAX, BOW_MAX])
    rates, lags = np.array([DELTA_RATE, BOW_RATE]), np.array([T_DELTA, T_BOW])
    full = np.sign(target - moment_of(position, U)) * limits
    reached = lambda t, x: moment_of(x, U) - target
    reached.terminal = True
    sol = solve_ivp(lambda t, x: np.clip((full - x) / lags, -rates, rates), (0.0, 10.0), position,
                    events=reached, max_step=1e-3, rtol=1e-10, atol=1e-12)
    return float(sol.t_events[0][0])


@pytest.mark.parametrize("U", [0.2, 0.4, 0.8, 1.6])
def test_lag_compensation_puts_the_lagged_actuators_where_it_allocated(allocator, U):
    half = 100  # steps of each sign of tau_c
    taus = [0.6 * sum(effectiveness(U)) * (1 if (k // half) % 2 == 0 else -1) for k in range(4 * half)]
    rows, positions = run_into_lagged_actuators(allocator(lag_compensation=True), taus, U)
    tau, allocated, moment = rows.T
    # the moment the actuators give at each step's end is the one the QP allocated
    assert np.max(np.abs(moment - allocated)) <= 1e-4 * sum(effectiveness(U))
    # and it swings from +tau_c to -tau_c no later than the actuators commanded all the way allow,
    # give or take the step it is allocated in: no lag left
    for start in (half, 2 * half, 3 * half):
        window = slice(start, start + half)
        inside = np.abs(moment[window] - tau[window]) <= 1e-3 * abs(tau[start])
        assert inside.any(), start
        limit = fastest_time_to(tau[start], positions[start], U)
        assert (np.argmax(inside) + 1) * 0.01 == pytest.approx(limit, abs=0.015), start


def test_without_compensation_the_same_commands_arrive_one_lag_late(allocator):
    U = 0.4
    taus = [0.6 * sum(effectiveness(U))] * 100
    late, _ = run_into_lagged_actuators(allocator(), taus, U)
    prompt, _ = run_into_lagged_actuators(allocator(lag_compensation=True), taus, U)

    def time_to(rows, share):
        return np.argmax(rows[:, 2] >= share * taus[0]) * 0.01

    # the bow thruster's lag (0.2 s) carries most of the moment at 0.4 m/s
    assert time_to(late, 0.95) - time_to(prompt, 0.95) >= 0.15
    assert time_to(prompt, 0.999) <= fastest_time_to(0.999 * taus[0], np.zeros(2), U) + 0.015


@pytest.mark.parametrize("U", [0.4, 1.6])
def test_lag_compensation_runs_into_saturation_as_fast_as_the_lagged_actuators_can(allocator, U):
    """Twice the authority asked: the actuators end at their amplitude limits, which the lag alone
    approaches (the reachable box's other edge), and get there no later than commanded all the way."""
    tau_max = sum(effectiveness(U))
    rows, positions = run_into_lagged_actuators(allocator(lag_compensation=True), [2.0 * tau_max] * 150, U)
    _, allocated, moment = rows.T
    assert np.max(np.abs(moment - allocated)) <= 1e-4 * tau_max
    assert np.all(np.abs(np.array(positions)) <= np.array([DELTA_MAX, BOW_MAX]) * (1 + 1e-12))
    near = np.argmax(moment >= 0.999 * tau_max)
    assert moment[near] >= 0.999 * tau_max
    assert (near + 1) * 0.01 == pytest.approx(fastest_time_to(0.999 * tau_max, np.zeros(2), U), abs=0.015)
