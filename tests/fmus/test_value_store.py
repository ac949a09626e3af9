"""The native layer's value store (components/fmukit/native/fmi2_python.c, docs/interop.md): fmi2Get* and
fmi2Set* served by C alone must behave as FMI 2.0 says, checked against the model description
(the start values it declares) and against the FMI types, through fmpy's own calls."""
from __future__ import annotations

import sys

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from components import registry
from fmu_harness import FmuUnderTest, fmu_path

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the native layer is linux64")
NAMES = registry.NAMES


def declared_starts(name):
    """Every Real, Integer and Boolean variable with its start value, as the XML declares it."""
    md = read_model_description(str(fmu_path(name)))
    parse = {"Real": float, "Integer": int, "Boolean": lambda text: text == "true"}
    return {v.name: (v.valueReference, v.type, parse[v.type](v.start))
            for v in md.modelVariables if v.type in parse and v.start is not None}


def read_all(fmu, starts):
    f = fmu.fmu
    out = {}
    for kind, get in (("Real", f.getReal), ("Integer", f.getInteger), ("Boolean", f.getBoolean)):
        names = [n for n, (_, t, _) in starts.items() if t == kind]
        if names:
            out.update(zip(names, get([starts[n][0] for n in names])))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_after_instantiation_every_value_is_the_declared_start_and_reset_brings_them_back(name):
    starts = declared_starts(name)
    fmu = FmuUnderTest(fmu_path(name))
    try:
        # pythonfmu writes a start with 16 significant digits: a Real may differ in its last bit
        expected = {n: pytest.approx(s, rel=1e-15, abs=0) if t == "Real" else s
                    for n, (_, t, s) in starts.items()}
        # FMI 2.0 lets a host read values from initialization mode on (not in 'instantiated')
        fmu.fmu.enterInitializationMode()
        assert read_all(fmu, starts) == expected
        fmu.fmu.exitInitializationMode()
        for _ in range(5):
            fmu.step(0.01)
        fmu.fmu.reset()
        fmu.fmu.setupExperiment(startTime=0.0)
        fmu.fmu.enterInitializationMode()
        assert read_all(fmu, starts) == expected
    finally:
        fmu.slave.close(terminate=False)


def test_a_value_set_is_read_back_before_any_step_and_reaches_the_model():
    fmu = FmuUnderTest(fmu_path("Plant"))
    try:
        fmu.initialize()
        f, vr = fmu.fmu, {v: fmu.vars[v].valueReference for v in ("delta_cmd", "delta", "psi")}
        f.setReal([vr["delta_cmd"]], [0.125])
        assert f.getReal([vr["delta_cmd"]]) == [0.125]
        assert f.getReal([vr["delta"]]) == [0.0]
        fmu.step(0.5)
        # the rudder (lag 1st order, rate limited) moved towards the command, only because the
        # model saw it; the heading follows
        delta = f.getReal([vr["delta"]])[0]
        assert 0.0 < delta < 0.125
        assert f.getReal([vr["psi"]])[0] != 0.0
    finally:
        fmu.slave.close(terminate=True)


def test_integers_and_booleans_go_both_ways():
    fmu = FmuUnderTest(fmu_path("Reference"))
    try:
        f = fmu.fmu
        linear, points = fmu.vars["heading_linear"].valueReference, fmu.vars["heading_points"].valueReference
        f.setBoolean([linear], [True])
        f.setInteger([points], [3])
        f.enterInitializationMode()  # where values can be read back (FMI 2.0)
        assert f.getBoolean([linear]) == [True]
        assert f.getInteger([points]) == [3]
        assert fmu.get("heading_linear") is True
    finally:
        fmu.slave.close(terminate=False)


@pytest.mark.parametrize("call, refs, words", [
    ("getReal", [0], "value reference 0 is the Integer variable 'fmi_status', not a Real one"),
    ("getInteger", [1], "is the Real variable"),
    ("setReal", [10_000], "value reference 10000 is not a variable of this FMU (valid are 0 to"),
    ("getBoolean", [0], "not a Boolean one"),
])
def test_a_reference_of_another_type_or_none_is_fmi2error_with_the_variable_named(call, refs, words):
    fmu = FmuUnderTest(fmu_path("Plant"))
    try:
        fmu.fmu.enterInitializationMode()  # where both gets and sets are allowed
        args = (refs, [1.0] * len(refs)) if call.startswith("set") else (refs,)
        with pytest.raises(FMICallException):
            getattr(fmu.fmu, call)(*args)
        assert any(words in text for _, text in fmu.messages), fmu.messages
        # the instance goes on: a good call after a bad one works
        assert fmu.fmu.getReal([fmu.vars["psi"].valueReference]) == [0.0]
    finally:
        fmu.slave.close(terminate=False)
