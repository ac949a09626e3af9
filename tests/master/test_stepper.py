"""The stepping loop in C (orchestrator/master/stepper.c) makes the Python loop's calls in the
Python loop's order: every signal identical, bit for bit, for both algorithms, with input
modifiers that fix and release an input, and a failing call named as the Python loop names it."""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest

import orchestrator
from orchestrator.master import stepper
from orchestrator.master.manipulators import Manipulator

ROOT = Path(__file__).resolve().parents[2]
SCENARIO3 = ROOT / "ssp" / "scenario3.json"

pytestmark = pytest.mark.skipif(stepper.library() is None, reason="no C compiler: only the Python loop runs")


class StuckThenFreed(Manipulator):
    """The rudder command fixed at 0.1 rad from 5 s, released at 12 s; the bow command of an
    unconnected-to-this-manipulator kind fixed at 0 from 8 s and never released."""

    def exposed(self):
        return ["plant.delta_cmd", "plant.u_bow_cmd"]

    def step_commencing(self, t, inputs, log):
        if abs(t - 5.0) < 1e-9:
            inputs.set("plant.delta_cmd", 0.1)
        if abs(t - 8.0) < 1e-9:
            inputs.set("plant.u_bow_cmd", 0.0)
        if abs(t - 12.0) < 1e-9:
            inputs.release("plant.delta_cmd")


def run(loop, monkeypatch, **kwargs):
    with monkeypatch.context() as m:
        if loop == "python":
            m.setattr(stepper, "_library", [None])
        result = orchestrator.simulate(SCENARIO3, stop_time=20.0, **kwargs)
    assert result.completed, result.reason
    return result


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_both_loops_give_the_same_signals_bit_for_bit(algorithm, monkeypatch):
    runs = {loop: run(loop, monkeypatch, algorithm=algorithm, manipulators=[StuckThenFreed()])
            for loop in ("python", "c")}
    py, c = runs["python"], runs["c"]
    assert list(py.signals) == list(c.signals)
    for name in py.signals:
        assert np.array_equal(py[name], c[name]), name
    # the manipulator acted: the plant's input held 0.1 between 5 and 12 s, then followed again
    t, cmd = c.time, c["plant.delta_cmd"]
    assert np.all(cmd[(t > 5.0 + 1e-9) & (t <= 12.0)] == 0.1)
    assert np.any(cmd[t > 12.5] != 0.1)
    assert np.all(c["plant.u_bow_cmd"][t > 8.0 + 1e-9] == 0.0)


def test_the_c_loop_is_the_one_that_runs():
    system = orchestrator.check(orchestrator.load(SCENARIO3))
    from orchestrator.master.execution import Execution
    execution = Execution(system)
    execution._instantiate()
    try:
        assert execution.algorithm.native is not None
        assert execution.algorithm.step == execution.algorithm.native.step
    finally:
        execution._close(orchestrator.master.result.Result(completed=False, steps=0, end_time=0.0))


@pytest.mark.parametrize("loop", ["python", "c"])
def test_a_failing_step_is_named_by_component_call_and_time(loop, monkeypatch):
    # a non-finite rudder command from 3 s: the plant refuses the step (fmi2Error)
    class Poison(Manipulator):
        def exposed(self):
            return ["plant.delta_cmd"]

        def step_commencing(self, t, inputs, log):
            if abs(t - 3.0) < 1e-9:
                inputs.set("plant.delta_cmd", float("nan"))

    with monkeypatch.context() as m:
        if loop == "python":
            m.setattr(stepper, "_library", [None])
        result = orchestrator.simulate(SCENARIO3, stop_time=10.0, manipulators=[Poison()])
    assert not result.completed
    assert result.reason.startswith("plant: fmi2DoStep returned error at t = 3 s")
    assert "input 'delta_cmd' = nan" in result.reason
    assert result.steps == 300


def test_a_kept_library_has_the_functions_fmpy_derives_and_outlives_its_instances():
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    from orchestrator.master.slave import FMU2SlaveCached, unpacked
    path = ROOT / "fmus" / "Plant.fmu"
    md = read_model_description(str(path))
    kw = dict(guid=md.guid, unzipDirectory=unpacked(path), modelIdentifier=md.coSimulation.modelIdentifier)
    fmpy_own = FMU2Slave(**kw)
    first = FMU2SlaveCached(**kw)     # the first instance keeps the library (if none did before)
    cached = FMU2SlaveCached(**kw)    # a later one takes it, and its functions, ready
    assert cached.dll is first.dll and FMU2SlaveCached._libraries[first.dll._name][0] is first.dll
    assert set(cached._functions) == set(fmpy_own._functions)
    for name, f in fmpy_own._functions.items():
        g = cached._functions[name]
        assert (g.argnames, g.argtypes, g.restype) == (f.argnames, f.argtypes, f.restype), name
        assert ctypes.cast(g, ctypes.c_void_p).value == ctypes.cast(f, ctypes.c_void_p).value, name
    # an instance freed leaves the library loaded for the next: made, stepped and freed in turn
    for fmu in (first, cached, FMU2SlaveCached(**kw)):
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
        speed = [v.valueReference for v in md.modelVariables if v.name == "U"]
        assert fmu.getReal(speed) == [pytest.approx(0.4, abs=0.01)]
        fmu.terminate()
        fmu.freeInstance()


def test_an_algorithm_of_ones_own_keeps_its_own_step(monkeypatch):
    from orchestrator.master import algorithm
    from orchestrator.master.execution import Execution

    calls = []

    class Counted(algorithm.GaussSeidel):  # a subclass: its step, not stepper.c's
        def step(self, t, h):
            calls.append(t)
            super().step(t, h)

    monkeypatch.setitem(algorithm.ALGORITHMS, "gauss-seidel", Counted)
    system = orchestrator.check(orchestrator.load(SCENARIO3).with_experiment(stop=0.5))
    result = Execution(system).run()
    assert result.completed and len(calls) == 50
