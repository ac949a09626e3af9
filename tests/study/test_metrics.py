"""The metric functions against signals whose answers are known in closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_study.metrics import parse_window
from orchestrator.analysis import (error_integrals, fraction, holds_band, integral, overshoot, ripple,
                                   rise_time, settling_time, total_variation)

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


def test_a_signal_that_enters_the_band_and_leaves_it_for_good_never_settles():
    y = np.where(T < 5.0, 1.0 - T / 5.0, 0.0) + np.where(T > 10.0, (T - 10.0) * 0.1, 0.0)
    assert settling_time(T, y, 0.0, 0.05) == math.inf
    # back in at 25 s and held to the end: settled at the last entry, 25 s (crossing interpolated)
    back = np.where(T > 25.0, 0.0, y)
    assert settling_time(T, back, 0.0, 0.05) == pytest.approx(25.0, abs=1e-3)


def test_a_ripple_wider_than_the_band_inside_it_at_the_window_end_is_not_settled():
    # +-1.5 band around the target, period 8 s, phase so that the window ends inside the band
    band, period = 1.0, 8.0
    y = 1.5 * band * np.sin(2 * math.pi * (T - 40.0) / period)   # y(40) = 0: inside at the end
    assert abs(y[-1]) <= band
    assert settling_time(T, y, 0.0, band) == math.inf             # last entry < 1 s before the end
    assert settling_time(T, y, 0.0, band, hold=0.0) < 40.0         # what a settling without hold said
    assert ripple(T, y, 2 * period) == pytest.approx(3.0 * band, rel=1e-4)
    assert not holds_band(settling_time(T, y, 0.0, band, hold=0.0), ripple(T, y, 2 * period), band)


def test_a_slow_ripple_that_stays_inside_longer_than_the_hold_still_fails_on_its_width():
    # period 60 s, +-1.5 band: inside for the last 60 asin(2/3) / 2 pi = 6.97 s, so it "settles" with
    # a 5 s hold, but its peak to peak over the 40 s is 1.5 (1 + sin 120°) = 2.8 band > the width 2 band
    band = 1.0
    y = 1.5 * band * np.sin(2 * math.pi * (T - 40.0) / 60.0)
    ts = settling_time(T, y, 0.0, band)
    assert 40.0 - ts == pytest.approx(60.0 * math.asin(2 / 3) / (2 * math.pi), abs=1e-3)
    assert ripple(T, y, 40.0) == pytest.approx(1.5 * (1 + math.sin(2 * math.pi / 3)), rel=1e-6)
    assert not holds_band(ts, ripple(T, y, 40.0), band)


def test_a_clean_step_settles_holds_and_a_short_hold_window_is_never():
    y = 1 - np.exp(-T / 2.0)
    ts = settling_time(T, y, 1.0, 0.02)
    assert ts == pytest.approx(-2.0 * math.log(0.02), abs=1e-4)
    assert holds_band(ts, ripple(T, y, 10.0), 0.02)
    # entering 2 s before the window's end cannot show a 5 s hold; a 1 s hold can
    t = T[T <= ts + 2.0]
    assert settling_time(t, y[: len(t)], 1.0, 0.02) == math.inf
    assert settling_time(t, y[: len(t)], 1.0, 0.02, hold=1.0) == pytest.approx(ts, abs=1e-4)
    # a signal in the band from the start settles at 0 if the window is at least the hold
    assert settling_time(T, np.zeros_like(T), 0.0, 0.1) == 0.0
    assert settling_time(T[T < 3.0], np.zeros(int(np.sum(T < 3.0))), 0.0, 0.1) == math.inf
    # a window shorter than the ripple window shows no steady state
    assert math.isnan(ripple(t[:100], y[:100], 10.0))


def test_a_nan_sample_is_outside_the_band():
    y = np.zeros_like(T)
    y[-10] = math.nan
    assert settling_time(T, y, 0.0, 0.1) == math.inf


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


def _channels(t, psi, psi_d):
    """The channels auv_study.metrics.compute reads, for a synthetic heading (actuators at rest)."""
    zeros = np.zeros_like(t)
    plant = {"t": t, "psi": psi, "delta": zeros, "u_bow": zeros, "b_rudder": zeros, "b_bow": zeros, "tau_act": zeros}
    return {"/plant": plant, "/reference": {"t": t, "psi_d": psi_d, "U_cmd": np.full_like(t, 0.4)},
            "/allocator": {"t": t, "delta_cmd": zeros, "u_bow_cmd": zeros, "tau_c": zeros}}


@pytest.mark.parametrize("inside_s, held", [(6.0, 0.0), (7.9, 0.0), (8.1, 1.0), (20.0, 1.0)])
def test_band_held_needs_the_band_for_a_whole_disturbance_period_not_only_the_hold(inside_s, held):
    """A turn that enters the 1 deg band ``inside_s`` before the window's end and stays: it has
    settled for the 5 s hold whenever inside_s > 5 s, but holds the band (band_held) only if it
    stays for a whole disturbance period T_d = 8 s, the one the run's metadata gives."""
    from auv_study.metrics import compute
    h, end = 0.01, 40.0
    t = np.round(np.arange(0.0, end + h / 2, h), 10)
    target = math.radians(30.0)
    # 1.5 deg off, then 0.5 deg: a peak to peak of 1 deg, inside the band's width, so that only
    # the time spent in the band can tell (the ripple test alone passes it)
    psi = np.where(t < end - inside_s, target - math.radians(1.5), target - math.radians(0.5))
    meta = {"parameters/plant": {"T_d": "8.0"}, "run": {"name": "synthetic"}}
    m = compute(_channels(t, psi, np.full_like(t, target)), meta)
    assert math.isfinite(m.settling_1deg_s) == (inside_s > 5.0)
    assert m.band_held == held, (inside_s, m.settling_1deg_s)
