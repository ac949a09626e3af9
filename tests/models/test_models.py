"""Unit tests of the plain models (components/models/), without FMI: the parameter declarations
and Fossen's integral sliding-mode law against hand-computed and analytic expectations."""
from __future__ import annotations

import dataclasses
import math

import pytest

from components.fmukit.variables import construct, parameters_of
from components.models.parameters import ParameterError
from components.models.physics import VehicleModel
from components.models.integral_smc import IntegralSlidingModeController, IntegralSMCParameters
from components.models.pid import PIDParameters
from components.models.smc import SMCParameters, SlidingModeController


def test_a_declared_range_is_checked_and_named_by_its_outside_name():
    with pytest.raises(ParameterError, match=r"parameter 'lambda' = -1.0 is invalid: valid is > 0"):
        SMCParameters(lam=-1.0).validate()
    with pytest.raises(ParameterError, match=r"'Kd' = -2.0 .* valid is >= 0"):
        PIDParameters(Kd=-2.0).validate()
    with pytest.raises(ParameterError, match=r"'N_ur' = 1.0 .* valid is <= 0"):
        VehicleModel(N_ur=1.0).validate()
    with pytest.raises(ParameterError, match=r"'phi' = nan .* a finite number"):
        SMCParameters(phi=math.nan).validate()


def test_the_variables_of_a_dataclass_and_its_construction_from_them_round_trip():
    """Every declared field becomes one variable with its default, unit and range, and a dataclass
    built back from variables set to other values carries exactly those values."""
    variables = {v.name: v for v in parameters_of(PIDParameters)}
    assert set(variables) == {"Kp", "Ki", "Kd"}  # model: a nested dataclass, not declared
    assert (variables["Kp"].start, variables["Kp"].unit, variables["Kp"].tunable) == (20.0, "N.m/rad", True)
    assert variables["Kd"].min == 0.0 and variables["Kd"].max is None
    assert parameters_of(SMCParameters)[0].name == "lambda" and parameters_of(SMCParameters)[0].min > 0.0
    values = type("Values", (), {"Kp": 2.5, "Ki": 7.0, "Kd": 0.5})()
    built = construct(PIDParameters, values, model=VehicleModel(m33=40.0))
    assert (built.Kp, built.Ki, built.Kd, built.model.m33) == (2.5, 7.0, 0.5, 40.0)
    for f in dataclasses.fields(SMCParameters):  # every SMC field but its nested model is declared
        assert f.name == "model" or "description" in f.metadata, f.name


def test_integral_smc_moment_is_fossen_s_law_by_hand():
    p = IntegralSMCParameters(lam=0.8, K_d=2.0, K_sigma=1.5, phi=0.2)
    c = IntegralSlidingModeController(p)
    c.e_int = 0.05
    psi, r, U, psi_d, psi_d_dot, psi_d_ddot = 0.15, 0.05, 0.6, 0.1, 0.02, 0.01
    o = c.compute(psi, r, U, psi_d, psi_d_dot, psi_d_ddot, h=0.01)
    e, e_dot, lam = 0.05, 0.03, 0.8
    sigma = e_dot + 2 * lam * e + lam ** 2 * 0.05
    v_r = psi_d_dot - 2 * lam * e - lam ** 2 * 0.05
    v_r_dot = psi_d_ddot - 2 * lam * e_dot - lam ** 2 * e
    m = VehicleModel()
    tau = m.m33 * v_r_dot + m.d33(U, r) * v_r - 2.0 * sigma - 1.5 * max(-1.0, min(1.0, sigma / 0.2))
    assert abs(tau) < m.tau_max(U)  # (inside the authority: the integral runs)
    assert o.sigma == pytest.approx(sigma, rel=1e-12) and o.v_r == pytest.approx(v_r, rel=1e-12)
    assert o.tau_c == pytest.approx(tau, rel=1e-12)
    assert c.e_int == pytest.approx(0.05 + 0.01 * e, rel=1e-12)  # Euler, after the moment


def _steady_error(controller, d: float, seconds: float = 120.0, h: float = 0.002) -> float:
    """The heading error after ``seconds`` holding psi_d = 0 against a constant moment d on the
    nominal yaw model m33 r_dot = tau + d - d33(U, r) r at 0.6 m/s, integrated by hand (RK-free
    Euler at a fine step: the law is the object, not the integrator)."""
    m, U, psi, r = VehicleModel(), 0.6, 0.2, 0.0
    for _ in range(int(seconds / h)):
        tau = controller.compute(psi, r, U, 0.0, 0.0, 0.0, h).tau_c
        tau = max(-m.tau_max(U), min(m.tau_max(U), tau))
        r += h * (tau + d - m.d33(U, r) * r) / m.m33
        psi += h * r
    return psi


def test_the_integral_removes_the_steady_error_the_boundary_layer_leaves():
    """Inside its boundary layer the SMC leaves e = phi d / (K lambda) against a constant d (the
    analytic value of test_controller_fmus); the integral law's surface drives the error to zero."""
    d = 1.5
    smc = SlidingModeController(SMCParameters())
    expected = 0.1 * d / (1.4 * VehicleModel().tau_max(0.6) * 1.0)
    assert _steady_error(smc, d) == pytest.approx(expected, rel=0.02)  # d pushes the heading past psi_d
    assert abs(_steady_error(IntegralSlidingModeController(), d)) < 1e-3 * expected


def test_integral_smc_holds_its_integrator_while_saturated_against_the_error():
    c = IntegralSlidingModeController()
    o = c.compute(psi=-1.5, r=0.0, U=0.8, psi_d=0.0, psi_d_dot=0.0, psi_d_ddot=0.0, h=0.1)  # e < 0: tau > max
    assert o.tau_c > VehicleModel().tau_max(0.8) and not o.integrating and c.e_int == 0.0
    o = c.compute(psi=-0.001, r=0.0, U=0.8, psi_d=0.0, psi_d_dot=0.0, psi_d_ddot=0.0, h=0.1)
    assert o.integrating and c.e_int == pytest.approx(-0.0001)


def test_the_command_reaching_a_position_is_solved_to_round_off():
    """The lag-compensating allocator's command, run through the actuator's own response (the rate
    limit until (c - x)/T falls to it, then the lag, written out by hand): it lands on the asked
    position to 1e-12, over random starts, targets in the reachable box, lags, rates and steps.
    (Newton from the step's start, as first written, missed by up to 3e-9.)"""
    import random
    from components.models.allocation import command_reaching, reachable_interval

    def reached(c, x, rate, lag, h):
        sign = 1.0 if c >= x else -1.0
        t1 = min(h, max(0.0, (abs(c - x) - lag * rate) / rate))  # at the rate limit until then
        at = x + sign * rate * t1
        return c + (at - c) * math.exp(-(h - t1) / lag)

    rng = random.Random(30)
    for _ in range(20000):
        rate, lag, h = rng.choice([(2.0, 0.1, 0.01), (2.0, 0.2, 0.01), (2.0, 0.2, 0.05), (1.0, 0.1, 0.001)])
        x = rng.uniform(-1.0, 1.0)
        lo, hi = reachable_interval(x, rate, lag, h)
        a = rng.uniform(lo, hi)
        c = command_reaching(a, x, rate, lag, h)
        assert -1.0 <= c <= 1.0
        if abs(c) < 1.0:  # a saturated command reaches the box's edge, approached by the lag alone
            assert reached(c, x, rate, lag, h) == pytest.approx(a, abs=1e-12), (a, x, rate, lag, h)
