"""The metric functions against signals whose answers are known in closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_study.metrics import parse_window
from orchestrator.analysis import (error_integrals, fraction, integral, overshoot, rise_time,
                                   settling_time, total_variation)

T = np.linspace(0.0, 40.0, 40001)


def test_first_order_step():
    tau, step = 2.0, 1.0
    y = step * (1 - np.exp(-T / tau))
    # |y - 1| = e^{-t/tau} <= band  from  t = -tau ln(band)
    assert settling_time(T, y, step, 0.02) == pytest.approx(-tau * math.log(0.02), abs=1e-4)
    assert settling_time(T, y, step, 0.05) == pytest.approx(-tau * math.log(0.05), abs=1e-4)
    assert overshoot(y, 0.0, step) == 0.0
    assert rise_time(T, y, 0.0, step) == pytest.approx(tau * math.log(9.0), abs=1e-4)  # ln(0.9/0.1)
    # IAE of the error 1 - y = e^{-t/tau} is tau; ISE tau/2; ITAE tau^2 (to 40 s: e^-20 is nothing)
    ints = error_integrals(T, 1 - y)
    assert ints["IAE"] == pytest.approx(tau, rel=1e-6)
    assert ints["ISE"] == pytest.approx(tau / 2, rel=1e-6)
    assert ints["ITAE"] == pytest.approx(tau ** 2, rel=1e-6)


def test_damped_second_order_step():
    zeta, wn = 0.3, 2.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    phi = math.acos(zeta)
    y = 1 - np.exp(-zeta * wn * T) * np.sin(wd * T + phi) / math.sqrt(1 - zeta ** 2)
    assert overshoot(y, 0.0, 1.0) == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-4)
    # A step downwards is measured the same way.
    assert overshoot(5.0 - 5.0 * y, 5.0, 0.0) == pytest.approx(overshoot(y, 0.0, 1.0), rel=1e-9)
    # The envelope bounds the settling time: the last exit from the 2 % band lies within it.
    envelope = -math.log(0.02 * math.sqrt(1 - zeta ** 2)) / (zeta * wn)
    ts = settling_time(T, y, 1.0, 0.02)
    assert envelope - 2 * math.pi / wd < ts <= envelope


def test_pure_ramp_integrals():
    a, t = 0.5, np.linspace(0.0, 10.0, 10001)
    ints = error_integrals(t, a * t)
    assert ints["IAE"] == pytest.approx(a * 10 ** 2 / 2, rel=1e-6)
    assert ints["ISE"] == pytest.approx(a * a * 10 ** 3 / 3, rel=1e-6)
    assert ints["ITAE"] == pytest.approx(a * 10 ** 3 / 3, rel=1e-6)
    assert settling_time(t, a * t, 0.0, 1.0) == math.inf  # leaves the band for good
    assert integral(t, np.ones_like(t)) == pytest.approx(10.0)


def test_window_starting_late_measures_time_from_its_start():
    t = T[T >= 10.0]
    y = 1 - np.exp(-(t - 10.0) / 2.0)
    assert settling_time(t, y, 1.0, 0.02) == pytest.approx(-2.0 * math.log(0.02), abs=1e-4)


def test_total_variation_and_fractions():
    u = np.array([0.0, 0.5, -0.5, -0.5, 0.5])
    assert total_variation(u, 0.5) == pytest.approx((0.5 + 1.0 + 0.0 + 1.0) / 0.5)
    assert fraction(np.abs(u) >= 0.49) == pytest.approx(0.8)


def test_window_text_is_checked():
    assert parse_window("30:80") == (30.0, 80.0)
    with pytest.raises(ValueError, match="START:END"):
        parse_window("30-80")
    with pytest.raises(ValueError, match="after START"):
        parse_window("80:30")
