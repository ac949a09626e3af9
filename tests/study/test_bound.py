"""The physical limit of a heading step (auv_study/bound.py) against the bang-bang solution, its
growth with the step, and the best controllers' co-simulated settling times."""
from __future__ import annotations

import math

import pytest

import orchestrator
from auv_study.bound import minimum_settling_time
from auv_study.metrics import result_metrics
from auv_study.paper import WINDOWS
from components.models.physics import VehicleModel
from components.models.plant import PlantParameters
from fmu_harness import ROOT

STEP = math.radians(90.0)


def test_with_instant_actuators_and_no_damping_the_bound_is_the_bang_bang_time():
    v = VehicleModel(N_ur=0.0, N_rr=0.0, delta_rate_max=1e3, u_bow_rate_max=1e3)
    p = PlantParameters(vehicle=v, T_delta=1e-3, T_bow=1e-3)
    tau, m33, n = v.tau_max(0.4), v.m33, 200
    for band in (1e-7, 1e-3):
        b = minimum_settling_time(STEP, 0.4, band, vehicle=v, plant=p, intervals=n)
        # Full moment one way then the other, to rest at the band's far edge; the band is entered
        # while braking over its width 2 band: T = 2 sqrt(m33 (step + band)/tau) - sqrt(4 band m33/tau).
        expected = 2 * math.sqrt(m33 * (STEP + band) / tau) - math.sqrt(4 * band * m33 / tau)
        assert b.status == "solved"
        # The actuators' rates are constant over each of the n intervals: each reversal of the
        # moment takes one interval, so the discrete optimum is within about an interval.
        assert abs(b.time_s - expected) <= 1.5 * b.time_s / n, (band, b.time_s, expected)
    assert expected < 2 * math.sqrt(m33 * STEP / tau)  # the band saves time, as it should


def test_the_bound_grows_with_the_step():
    times = [minimum_settling_time(math.radians(s), 0.4).time_s for s in (10, 20, 45, 90)]
    assert all(a < b for a, b in zip(times, times[1:])), times


def test_no_controller_settles_faster_than_the_bound():
    bound = minimum_settling_time(STEP, 0.4, disturbance=True, disturbance_time0=30.0).time_s
    settled = {}
    for name in ("scenario3", "scenario3_refmodel", "scenario3_planned", "scenario3_best", "scenario3_rudder",
                 "scenario3_pid"):
        result = orchestrator.simulate(ROOT / "ssp" / f"{name}.json")
        settled[name] = result_metrics(result, WINDOWS["scenario3"]).settling_1deg_s
    # PID never holds the 1 deg band (its ripple is wider): it cannot beat the bound, and is not
    # counted; every other controller settles, and none faster than the bound
    assert settled.pop("scenario3_pid") == math.inf
    for name, settle in settled.items():
        assert math.isfinite(settle) and bound <= settle, (name, bound, settle)
    # the tightest, whichever it is (the reference model was tuned on this very turn), and the
    # recommended controller, tuned on nothing in particular: both within 10 % of the bound
    assert min(settled.values()) <= 1.10 * bound and settled["scenario3_best"] <= 1.10 * bound, settled
    # and the real actuators and damping cost time against the ideal bang-bang figure
    assert bound > 2 * math.sqrt(VehicleModel().m33 * STEP / VehicleModel().tau_max(0.4))


def test_stopping_on_the_target_with_instant_actuators_and_no_damping_is_the_bang_bang_stop():
    """Full moment, then full braking onto the target itself: the band is entered on the braking
    arc at psi = step - band, T = 2 sqrt(step / a) - sqrt(2 band / a) with a = tau_max / m33."""
    v = VehicleModel(N_ur=0.0, N_rr=0.0, delta_rate_max=1e3, u_bow_rate_max=1e3)
    p = PlantParameters(vehicle=v, T_delta=1e-3, T_bow=1e-3)
    a, n = v.tau_max(0.4) / v.m33, 200
    band = math.radians(1.0)
    b = minimum_settling_time(STEP, 0.4, band, vehicle=v, plant=p, intervals=n, stop_on_target=True)
    expected = 2 * math.sqrt(STEP / a) - math.sqrt(2 * band / a)
    assert b.status == "solved" and abs(b.time_s - expected) <= 1.5 * b.time_s / n, (b.time_s, expected)


def test_stopping_on_the_target_costs_a_few_percent_of_the_band_bound_and_never_passes_it():
    band = minimum_settling_time(STEP, 0.4)
    stop = minimum_settling_time(STEP, 0.4, stop_on_target=True)
    assert band.status == stop.status == "solved"
    assert 1.0 < stop.time_s / band.time_s < 1.06, (stop.time_s, band.time_s)  # 1.022 measured
    assert max(stop.psi) <= STEP + 1e-7 and abs(stop.psi[-1] - STEP) < 1e-7
    assert max(band.psi) > STEP  # the band bound uses the band's far half: it passes the target


def test_a_cached_envelope_table_gets_its_stop_on_target_bounds_without_its_band_bounds_recomputed(tmp_path):
    """bounds.csv from before the stop-on-target column: the band bound is kept as written (99 s
    here, which no solve would give) and the stop-on-target bound is added; being the same problem
    with two more constraints, it is at least the band bound a solve gives."""
    import csv
    from auv_study import envelope_bounds
    cached = tmp_path / "bounds.csv"
    with cached.open("w", newline="") as f:
        w = csv.DictWriter(f, ["U", "step_deg", "bound_s", "bang_bang_s", "status"])
        w.writeheader()
        w.writerow({"U": 0.8, "step_deg": 45.0, "bound_s": 99.0, "bang_bang_s": 1.0, "status": "solved"})
    rows = envelope_bounds.load_or_compute(cached, [0.8], [45], 0.01, stop_on_target=True)
    assert rows[0]["bound_s"] == 99.0
    band = envelope_bounds.compute([0.8], [45], 0.01)[0]["bound_s"]
    assert band <= rows[0]["stop_bound_s"] <= 1.1 * band, (band, rows[0]["stop_bound_s"])
    again = envelope_bounds.load_or_compute(cached, [0.8], [45], 0.01, stop_on_target=True)  # now from the file
    assert again[0]["stop_bound_s"] == pytest.approx(rows[0]["stop_bound_s"], rel=1e-12)
