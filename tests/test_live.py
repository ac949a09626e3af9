"""Watching and steering a run (issue 32): real-time pacing against the wall clock, tunable gains
set between steps, the live Foxglove WebSocket server checked with a client nobody here wrote."""
from __future__ import annotations

import time

import numpy as np
import pytest

from fmu_harness import ROOT, FmuUnderTest, fmu_path
import orchestrator
from orchestrator import Observer

SCENARIO1 = ROOT / "ssp" / "scenario1.json"


class WallClock(Observer):
    """When each step's values were out (before the pacer waits for the next deadline)."""

    def __init__(self):
        self.walls, self.times = [], []

    def stepped(self, k, t):
        self.walls.append(time.monotonic())
        self.times.append(t)


@pytest.mark.parametrize("factor, stop, tolerance", [(1.0, 20.0, 0.01), (5.0, 20.0, 0.02)])
def test_a_paced_run_takes_its_simulated_time_over_the_factor_and_does_not_drift(factor, stop, tolerance):
    clock = WallClock()
    result = orchestrator.simulate(SCENARIO1, stop_time=stop, record=None, realtime=factor, observers=[clock])
    assert result.completed, result.reason
    loop = result.timings["loop"]  # the master's own perf_counter, not the pacer's clock
    assert abs(loop - stop / factor) <= tolerance * stop / factor, loop
    # Each step's values come out after the previous step's deadline and within a few ms of it,
    # at the end of the run as at its start: the schedule is absolute, not step by step.
    walls, times = np.array(clock.walls), np.array(clock.times)
    late = walls[1:] - (walls[0] + (times[:-1] - times[0]) / factor)
    assert late.min() >= -1e-4, late.min()
    assert np.percentile(late, 99) < 0.005, np.percentile(late, 99)
    assert abs(np.median(late[-200:]) - np.median(late[:200])) < 0.002  # no drift
    assert result.realtime["kept_up"] and abs(result.realtime["achieved"] - factor) < tolerance * factor


def test_a_run_too_slow_for_its_factor_says_so_once_with_the_measured_factor():
    result = orchestrator.simulate(SCENARIO1, stop_time=30.0, step=0.001, record=None, realtime=500.0)
    assert result.completed, result.reason
    said = [text for _, component, _, text in result.log if "cannot keep up" in text]
    assert len(said) == 1, said
    measured = float(said[0].split(": ")[2].split("x")[0])
    whole = result.simulated / result.timings["loop"]  # independent: simulated over the loop's wall time
    assert measured < 0.98 * 500 and 0.5 * whole < measured < 2.0 * whole, (measured, whole)
    assert not result.realtime["kept_up"] and abs(result.realtime["achieved"] - whole) < 0.1 * whole


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "fast"])
def test_a_real_time_factor_that_is_not_a_positive_number_is_refused_by_name(bad):
    with pytest.raises(orchestrator.InvalidSystem) as err:
        orchestrator.simulate(SCENARIO1, stop_time=1.0, record=None, realtime=bad)
    assert "realtime" in str(err.value) and "factor > 0" in str(err.value)


def test_a_tunable_gain_set_between_steps_changes_the_law_from_the_next_step():
    """The SMC FMU with K_factor set to 0.7 after 50 steps against the plain controller retuned at
    the same step: equal outputs at every step (a fixed parameter stays refused in step mode)."""
    from components.physics import VehicleModel
    from components.smc import SlidingModeController, SMCParameters
    fmu = FmuUnderTest(fmu_path("SMC")).initialize()
    plain = SlidingModeController(SMCParameters(model=VehicleModel()))
    h = 0.01
    inputs = dict(psi=0.1, r=0.02, U=0.5, psi_d=0.6, psi_d_dot=0.0, psi_d_ddot=0.0)
    try:
        for k in range(100):
            if k == 50:
                fmu.set(K_factor=0.7)
                plain.retune(K_factor=0.7)
            fmu.step(h, **inputs)
            expected = plain.compute(inputs["psi"], inputs["r"], inputs["U"], inputs["psi_d"], 0.0, 0.0, h)
            assert fmu.get("tau_c") == expected.tau_c and fmu.get("K_eff") == expected.K_eff, k
        assert fmu.get("K_eff") == pytest.approx(0.7 * VehicleModel().tau_max(0.5), rel=1e-12)
        with pytest.raises(Exception):
            fmu.set(m33_hat=30.0)  # fixed: refused in step mode, as FMI 2.0 says
    finally:
        fmu.close()


def test_a_tunable_gain_out_of_its_range_refuses_the_next_step_by_name():
    fmu = FmuUnderTest(fmu_path("PID")).initialize()
    try:
        fmu.step(0.01, psi=0.0, r=0.0, U=0.5, psi_d=0.1, psi_d_dot=0.0, psi_d_ddot=0.0)
        fmu.set(Kp=-2.0)
        with pytest.raises(Exception):
            fmu.step(0.01)
        assert any("Kp" in text and "-2.0" in text and ">= 0" in text for _, text in fmu.messages), fmu.messages
    finally:
        fmu.close()


def _cli(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize("value", ["0", "-2", "nan", "inf", "fast"])
def test_the_cli_refuses_a_real_time_factor_that_is_not_positive_naming_the_option(value):
    run = _cli("run", SCENARIO1, "--stop-time", "1", "--realtime", value)
    assert run.returncode == 2 and "argument --realtime" in run.stderr and "Traceback" not in run.stderr, run.stderr


def test_the_cli_summary_gives_the_factor_asked_and_achieved(tmp_path):
    run = _cli("run", SCENARIO1, "--stop-time", "2", "--realtime", "4", "-o", tmp_path / "s.mcap", "-q")
    assert run.returncode == 0, run.stderr
    achieved = float(run.stdout.split("paced at 4x, achieved ")[1].split("x")[0])
    assert abs(achieved - 4.0) < 0.08, run.stdout
