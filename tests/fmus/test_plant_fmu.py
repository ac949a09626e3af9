"""Plant.fmu against closed-form solutions of the yaw, surge and actuator equations (docs/physics-corrections.md).

Expected values are computed here from the equations and the parameter table, not from the code.
"""
from __future__ import annotations

import math

import pytest


RHO, L, NPRIME = 1026.0, 1.8, 0.00505
N_UUD = 0.5 * RHO * L ** 3 * NPRIME          # 15.11 kg/rad
M33, N_UR, N_RR, B0, ALPHA = 50.0, -7.0, -49.0, 14.0, 4.0
DELTA_MAX, DELTA_RATE = math.radians(30), math.radians(60)
OUTS = ("psi", "r", "U", "delta", "u_bow", "tau_act", "tau_dist")


@pytest.fixture
def plant(fmu):
    """Plant.fmu without the disturbance unless a test asks for it."""
    return lambda **params: fmu("Plant", **{"A_d": 0.0, **params})


def test_calculated_parameters_follow_the_parameter_table(plant):
    p = plant()
    assert p.get("m33") == pytest.approx(M33)
    assert p.get("N_uud") == pytest.approx(N_UUD)


def test_steady_yaw_rate_under_a_constant_moment_solves_the_damping_balance(plant):
    # With the rudder held at delta, m33 r_dot = 0 at  tau = (-N_ur U - N_rr |r|) r.
    U, delta = 0.4, math.radians(20)
    tau = N_UUD * U ** 2 * delta
    a, b = -N_UR * U, -N_RR
    r_expected = (-a + math.sqrt(a * a + 4 * b * tau)) / (2 * b)
    # The slowest mode near the balance decays with (a + 2 b r) / m33 = 0.26 /s: 60 s is e^-16.
    p = plant(U0=U, delta0=delta)
    rows = p.run(60.0, 0.01, OUTS, delta_cmd=delta, u_bow_cmd=0.0, U_cmd=U)
    assert rows[-1]["r"] == pytest.approx(r_expected, rel=1e-6)
    assert rows[-1]["tau_act"] == pytest.approx(tau, rel=1e-9)


def test_free_decay_matches_the_analytic_solution_of_the_yaw_equation(plant):
    # m r' = -(a + b r) r for r > 0:  r(t) = a / (C e^{kt} - b),  C = a/r0 + b,  k = a/m
    # psi(t) = psi0 + (m/b) ln((C - b e^{-kt}) / (C - b))
    U, r0, psi0 = 0.8, 0.5, 0.3
    a, b, m = -N_UR * U, -N_RR, M33
    C, k = a / r0 + b, a / m
    p = plant(U0=U, r0=r0, psi0=psi0)
    rows = p.run(20.0, 0.01, OUTS, delta_cmd=0.0, u_bow_cmd=0.0, U_cmd=U)
    for row in rows[::100]:
        t = row["t"]
        assert row["r"] == pytest.approx(a / (C * math.exp(k * t) - b), rel=1e-7, abs=1e-12)
        assert row["psi"] == pytest.approx(psi0 + m / b * math.log((C - b * math.exp(-k * t)) / (C - b)),
                                           rel=1e-7)


def test_surge_speed_follows_its_command_through_a_first_order_lag(plant):
    p = plant(U0=0.4, T_U=1.5)
    rows = p.run(5.0, 0.01, OUTS, delta_cmd=0.0, u_bow_cmd=0.0, U_cmd=0.8)
    for row in rows[::50]:
        assert row["U"] == pytest.approx(0.8 - 0.4 * math.exp(-row["t"] / 1.5), rel=1e-8)


def test_rudder_is_rate_limited_then_saturated(plant):
    p = plant()
    rows = p.run(1.5, 0.01, OUTS, delta_cmd=math.radians(45), u_bow_cmd=0.0, U_cmd=0.4)
    deltas = [0.0] + [r["delta"] for r in rows]
    steps = [b - a for a, b in zip(deltas, deltas[1:])]
    assert max(steps) <= DELTA_RATE * 0.01 * (1 + 1e-9)
    # Far from the target the slew limit binds: a straight ramp at 60 deg/s.
    at_025 = next(r for r in rows if abs(r["t"] - 0.25) < 1e-9)
    assert at_025["delta"] == pytest.approx(DELTA_RATE * 0.25, rel=1e-9)
    assert max(deltas) <= DELTA_MAX + 1e-12
    # The ramp ends where the lag asks for less than the slew limit, DELTA_MAX - delta = rate T
    # (t1 = 0.4 s); from there an exponential approach to the saturated command.
    T = 0.1
    t1 = (DELTA_MAX - DELTA_RATE * T) / DELTA_RATE
    for row in rows:
        if row["t"] > t1 + 0.05:
            expected = DELTA_MAX - DELTA_RATE * T * math.exp(-(row["t"] - t1) / T)
            assert row["delta"] == pytest.approx(expected, abs=1e-7)


def test_small_rudder_command_follows_the_servo_lag(plant):
    # 2 deg: (cmd - delta) / T = 0.35 rad/s < 1.05 rad/s, so the rate limit never binds.
    cmd, T = math.radians(2), 0.1
    p = plant()
    rows = p.run(0.5, 0.01, OUTS, delta_cmd=cmd, u_bow_cmd=0.0, U_cmd=0.4)
    for row in rows[::5]:
        assert row["delta"] == pytest.approx(cmd * (1 - math.exp(-row["t"] / T)), rel=1e-6)


def test_bow_thruster_lag_rate_limit_and_saturation(plant):
    p = plant()
    rows = p.run(2.0, 0.01, OUTS, delta_cmd=0.0, u_bow_cmd=-3.0, U_cmd=0.4)
    values = [0.0] + [r["u_bow"] for r in rows]
    assert min(b - a for a, b in zip(values, values[1:])) >= -2.0 * 0.01 * (1 + 1e-9)
    assert min(values) >= -1.0 - 1e-12
    T, rate = 0.2, 2.0
    t1 = (1.0 - rate * T) / rate  # end of the ramp, 0.3 s
    expected = -1.0 + rate * T * math.exp(-(rows[-1]["t"] - t1) / T)
    assert values[-1] == pytest.approx(expected, abs=1e-7)
    small = plant()
    rows = small.run(1.0, 0.01, OUTS, delta_cmd=0.0, u_bow_cmd=0.1, U_cmd=0.4)
    for row in rows[::10]:
        assert row["u_bow"] == pytest.approx(0.1 * (1 - math.exp(-row["t"] / 0.2)), rel=1e-6)


@pytest.mark.parametrize("U", [0.4, 0.8])
def test_actuator_moment_is_the_effectiveness_sum(plant, U):
    p = plant(U0=U)
    rows = p.run(1.0, 0.01, OUTS, delta_cmd=math.radians(10), u_bow_cmd=0.5, U_cmd=U)
    for row in rows[::10]:
        expected = N_UUD * U ** 2 * row["delta"] + B0 * math.exp(-ALPHA * U ** 2) * row["u_bow"]
        assert row["tau_act"] == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_disturbance_is_the_configured_sinusoid(plant):
    p = plant(A_d=1.0, T_d=8.0, phase_d=0.5)
    rows = p.run(10.0, 0.01, OUTS, delta_cmd=0.0, u_bow_cmd=0.0, U_cmd=0.4)
    for row in rows[::37]:
        assert row["tau_dist"] == pytest.approx(math.sin(2 * math.pi * row["t"] / 8.0 + 0.5), abs=1e-12)


def test_internal_step_does_not_change_the_result_beyond_rk4_accuracy(plant):
    coarse = plant(A_d=1.0, h_max=0.01)
    fine = plant(A_d=1.0, h_max=0.001)
    kw = dict(delta_cmd=math.radians(5), u_bow_cmd=0.3, U_cmd=0.6)
    a = coarse.run(10.0, 0.01, OUTS, **kw)[-1]
    b = fine.run(10.0, 0.01, OUTS, **kw)[-1]
    assert a["psi"] == pytest.approx(b["psi"], rel=1e-6)


def test_the_plain_model_is_usable_without_fmi_and_the_fmu_adds_nothing(plant):
    from components.models.physics import VehicleModel
    from components.models.plant import PlantParameters, YawPlant

    # The FMU computes N_uud from rho, L and N'_delta (15.109); the table rounds it to 15.1.
    direct = YawPlant(PlantParameters(VehicleModel(N_uud=N_UUD)))  # A_d = 1, as in the FMU below
    fmu = plant(A_d=1.0)
    for k in range(300):
        cmd = dict(delta_cmd=0.3 * math.sin(k / 30), u_bow_cmd=0.5, U_cmd=0.6)
        direct.step(k * 0.01, 0.01, **cmd)
        fmu.step(0.01, **cmd)
    for name, value in direct.outputs().items():
        if name in OUTS:
            assert fmu.get(name) == pytest.approx(value, rel=1e-12, abs=1e-15), name


def test_the_fast_step_is_textbook_rk4_on_the_physics_functions_to_the_last_bit():
    """YawPlant.step writes RK4 and the derivative out on plain floats, for speed: it must give
    the same doubles as rk4_step over the derivative composed from physics.py's named functions."""
    import random
    from components.models.physics import sat
    from components.models.plant import PlantParameters, PlantState, YawPlant, actuator_rate, disturbance, rk4_step

    random.seed(3)
    for trial in range(10):
        p = PlantParameters(A_d=random.uniform(0, 3), T_d=random.uniform(2, 20), phase_d=random.uniform(0, 6),
                            T_delta=random.uniform(0.05, 0.5), h_max=random.choice([0.005, 0.002]))
        v = p.vehicle
        plant = YawPlant(p, PlantState(psi=random.uniform(-3, 3), r=random.uniform(-0.5, 0.5),
                                       U=random.uniform(0, 1.6)))
        x = list(plant.x)
        for k in range(200):
            dc, bc, Uc = random.uniform(-1, 1), random.uniform(-2, 2), random.uniform(0, 1.6)

            def textbook(t, s):
                psi, r, U, delta, u_bow = s
                tau = v.b_rudder(U) * delta + v.b_bow(U) * u_bow + disturbance(t, p) - v.d33(U, r) * r
                return (r, tau / v.m33, (Uc - U) / p.T_U,
                        actuator_rate(delta, dc, v.delta_max, p.T_delta, v.delta_rate_max),
                        actuator_rate(u_bow, bc, v.u_bow_max, p.T_bow, v.u_bow_rate_max))

            t, h = k * 0.01, 0.01
            n = math.ceil(h / p.h_max - 1e-9)
            for i in range(n):
                x = rk4_step(textbook, t + i * h / n, x, h / n)
            x[3] = max(-v.delta_max, min(v.delta_max, x[3]))
            x[4] = max(-v.u_bow_max, min(v.u_bow_max, x[4]))
            plant.step(t, h, dc, bc, Uc)
            assert plant.x == x, (trial, k)
            assert sat(dc, v.delta_max) == max(-v.delta_max, min(v.delta_max, dc))
