"""Reference.fmu: profile tables as the user writes them, and the reference model's limits."""
from __future__ import annotations

import math

import pytest

from fmu_harness import FmuUnderTest, fmu_path

OUTS = ("psi_d", "psi_d_dot", "psi_d_ddot", "U_cmd")


@pytest.fixture
def reference(fmu):
    return lambda **params: fmu("Reference", **params)


def test_scenario2_steps_arrive_at_their_times(reference):
    ref = reference(heading_table_deg="0 0; 5 10; 20 20; 35 10; 50 0; 65 -10")
    rows = {round(r["t"], 2): r for r in ref.run(80.0, 0.01, OUTS)}
    expect = {4.99: 0, 5.0: 10, 19.99: 10, 20.0: 20, 35.0: 10, 50.0: 0, 64.99: 0, 65.0: -10, 80.0: -10}
    for t, deg in expect.items():
        assert math.degrees(rows[t]["psi_d"]) == pytest.approx(deg, abs=1e-12), t
        assert rows[t]["psi_d_dot"] == 0.0


def test_speed_profile_doubles_at_40_s(reference):
    ref = reference()
    rows = {round(r["t"], 2): r for r in ref.run(80.0, 0.1, OUTS)}
    assert rows[39.9]["U_cmd"] == 0.4 and rows[40.0]["U_cmd"] == 0.8 and rows[80.0]["U_cmd"] == 0.8


def test_linear_profile_gives_the_slope_as_desired_rate(reference):
    ref = reference(heading_table_deg="0 0; 10 20; 20 20", heading_interpolation="linear")
    rows = {round(r["t"], 2): r for r in ref.run(20.0, 0.5, OUTS)}
    assert math.degrees(rows[5.0]["psi_d"]) == pytest.approx(10.0)
    assert math.degrees(rows[5.0]["psi_d_dot"]) == pytest.approx(2.0)
    assert rows[15.0]["psi_d_dot"] == 0.0


def test_table_is_read_with_commas_newlines_and_spaces(reference):
    ref = reference(heading_table_deg=" 0, 5 ;\n 1 ,-5 ")
    rows = ref.run(2.0, 0.5, OUTS)
    assert math.degrees(rows[0]["psi_d"]) == pytest.approx(5.0)
    assert math.degrees(rows[-1]["psi_d"]) == pytest.approx(-5.0)


def test_reference_model_honours_rate_and_acceleration_limits(reference):
    rate_max, accel_max = 0.2, 0.1
    ref = reference(heading_table_deg="0 0; 1 90", use_reference_model=True,
                    rate_max=rate_max, accel_max=accel_max, wn=1.0)
    rows = ref.run(40.0, 0.01, OUTS)
    assert max(abs(r["psi_d_dot"]) for r in rows) <= rate_max + 1e-12
    assert max(abs(r["psi_d_ddot"]) for r in rows) <= accel_max + 1e-12
    assert max(abs(r["psi_d_dot"]) for r in rows) == pytest.approx(rate_max)  # the limit is reached
    assert rows[-1]["psi_d"] == pytest.approx(math.radians(90), abs=1e-4)
    assert max(r["psi_d"] for r in rows) <= math.radians(90) * 1.005  # no overshoot to speak of
    # psi_d_dot integrates to psi_d and psi_d_ddot to psi_d_dot (trapezoids; the kinks where a
    # limit engages cost a little accuracy, hence the tolerance).
    h = 0.01
    for value, rate in (("psi_d", "psi_d_dot"), ("psi_d_dot", "psi_d_ddot")):
        integral = sum(0.5 * h * (a[rate] + b[rate]) for a, b in zip(rows, rows[1:]))
        assert integral == pytest.approx(rows[-1][value] - rows[0][value], abs=2e-3)


def test_unlimited_reference_model_is_the_linear_third_order_filter(reference):
    # With limits far away, the step response of wn^3 / ((s + wn)(s^2 + 2 zeta wn s + wn^2)) at
    # zeta = 1 is 1 - e^{-wn t} (1 + wn t + (wn t)^2 / 2).
    wn, step = 0.8, math.radians(10)
    ref = reference(heading_table_deg="0 10", use_reference_model=True, wn=wn, zeta=1.0,
                    rate_max=100.0, accel_max=100.0, psi0=math.radians(10))
    ref_start = FmuUnderTest(fmu_path("Reference"), heading_table_deg="0 0; 0.001 10",
                             use_reference_model=True, wn=wn, rate_max=100.0, accel_max=100.0)
    ref_start.initialize()
    rows = ref_start.run(10.0, 0.01, OUTS)
    ref_start.close()
    for row in rows[99::100]:
        x = wn * row["t"]
        assert row["psi_d"] == pytest.approx(step * (1 - math.exp(-x) * (1 + x + x * x / 2)), abs=2e-4)
    # A vehicle that starts on the table's target needs no manoeuvre at all.
    assert ref.run(1.0, 0.01, OUTS)[-1]["psi_d"] == pytest.approx(step)


def test_reference_model_turns_the_short_way_round(reference):
    ref = reference(heading_table_deg="0 170; 1 -170", use_reference_model=True, psi0=math.radians(170))
    rows = ref.run(60.0, 0.01, OUTS)
    assert all(r["psi_d_dot"] >= -1e-12 for r in rows)  # 170 -> 190 (= -170): increasing only
    assert math.degrees(rows[-1]["psi_d"]) == pytest.approx(190.0, abs=0.01)


@pytest.mark.parametrize("model", ["filter", "planned"])
def test_a_reference_model_starts_on_the_vehicles_heading_not_on_the_table(reference, model):
    ref = reference(heading_table_deg="0 30", use_reference_model=True, reference_model=model, psi0=math.radians(-5))
    assert math.degrees(ref.get("psi_d")) == pytest.approx(-5.0)  # after initialization, before any step
    rows = ref.run(40.0, 0.01, OUTS)
    assert math.degrees(rows[0]["psi_d"]) == pytest.approx(-5.0, abs=0.1)
    assert math.degrees(rows[-1]["psi_d"]) == pytest.approx(30.0, abs=1e-3)
    assert max(abs(r["psi_d_dot"]) for r in rows) > 0.05  # it manoeuvred from -5 to 30


def test_the_numeric_tables_give_the_text_tables_profile_bit_for_bit(reference):
    """heading_points/heading_time_k/heading_value_k (rad) and their speed twins, the Booleans for
    the text choices, as the SSP export writes them for tools that pass no String: the same outputs
    to the last bit as the text tables (scenario 2's steps, linear, planned)."""
    from components.fmus.reference import portable_reference_parameters
    for text in ({"heading_table_deg": "0 0; 5 10; 20 20; 35 10; 50 0; 65 -10", "speed_table": "0 0.4; 40 0.8"},
                 {"heading_table_deg": "0 0; 10 20; 20 20", "heading_interpolation": "linear",
                  "speed_table": "0 0.2; 10 1.2", "speed_interpolation": "linear"},
                 {"heading_table_deg": "0 30; 30 -60", "use_reference_model": True, "reference_model": "planned"}):
        numeric = portable_reference_parameters(text)
        assert not any(isinstance(v, str) for v in numeric.values()), numeric
        a = reference(**text).run(80.0, 0.01, OUTS)
        b = reference(**numeric).run(80.0, 0.01, OUTS)
        assert a == b
    # the values are the table's degrees in rad: -60 deg is math.radians(-60)
    assert portable_reference_parameters({"heading_table_deg": "0 30; 30 -60"})["heading_value_2"] == math.radians(-60)
