"""Bad parameters are refused at initialization, bad inputs at doStep: fmi2Error and a log message
naming the variable and the valid range; the host never sees a crash or a NaN output."""
from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from fmu_harness import FmuUnderTest, fmu_path

FMI2_ERROR = 3
NAN, INF = float("nan"), float("inf")

BAD_PARAMETERS = [
    ("Plant", {"I_z": 10.0, "N_rdot": 15.0}, "m33", "> 0"),
    ("Plant", {"delta_max": -0.1}, "delta_max", "> 0"),
    ("Plant", {"u_bow_rate_max": 0.0}, "u_bow_rate_max", "> 0"),
    ("Plant", {"T_delta": -1.0}, "T_delta", "> 0"),
    ("Plant", {"N_ur": 3.0}, "N_ur", "<= 0"),
    ("Plant", {"delta0": 1.0}, "delta0", "delta_max"),
    ("Plant", {"A_d": NAN}, "A_d", "finite"),
    ("Plant", {"h_max": INF}, "h_max", "finite"),
    ("SMC", {"m33_hat": 0.0}, "m33", "> 0"),
    ("SMC", {"lambda": -1.0}, "lambda", "> 0"),
    ("SMC", {"phi": NAN}, "phi", "finite"),
    ("SMC", {"switching": "signum"}, "switching", "'sat'"),
    ("SMC", {"gain_schedule": "adaptive"}, "gain_schedule", "'tau_max'"),
    ("SMC", {"gain_schedule": "constant", "K": 0.0}, "K", "> 0"),
    ("PID", {"Kd": -8.0}, "Kd", ">= 0"),
    ("Allocator", {"Q_bow": 0.0}, "Q_bow", "in [1e-06, 1e+06]"),
    ("Allocator", {"Q_rudder": -1.0}, "Q_rudder", "in [1e-06, 1e+06]"),
    ("Allocator", {"W": 1e300}, "W", "in [1e-06, 1e+08]"),
    ("Plant", {"T_U": 1e-6}, "T_U", "or lower h_max"),
    ("Allocator", {"W": 0.0}, "W", "in [1e-06, 1e+08]"),
    ("Allocator", {"delta_rate_max": -1.0}, "delta_rate_max", "> 0"),
    ("Allocator", {"u_bow_max": NAN}, "u_bow_max", "finite"),
    ("RudderAllocator", {"delta_max": 0.0}, "delta_max", "> 0"),
    ("Reference", {"heading_table_deg": "0 30; ten 20"}, "heading_table_deg", "entry 2"),
    ("Reference", {"heading_points": 2, "heading_time_1": 5.0, "heading_time_2": 5.0}, "heading_time_2",
     "a time after heading_time_1"),
    ("Reference", {"heading_points": 17}, "heading_points", "16"),
    ("Reference", {"heading_points": 1, "heading_table_deg": "0 10"}, "heading_points", "one way"),
    # the text set to its own default is given too: the host's set is what counts, not the value
    ("Reference", {"speed_points": 1, "speed_table": "0 0.4; 40 0.8"}, "speed_points", "one way"),
    ("Reference", {"speed_points": 1, "speed_value_1": -0.2}, "speed_value_1", ">= 0"),
    ("Reference", {"heading_points": 1, "heading_value_1": NAN}, "heading_value_1", "finite"),
    ("Reference", {"heading_table_deg": "0 30; 10"}, "heading_table_deg", "pairs"),
    ("Reference", {"use_reference_model": True, "reference_model": "fastest"}, "reference_model", "'planned'"),
    ("Reference", {"use_reference_model": True, "reference_model": "planned", "authority_margin": 1.5},
     "authority_margin", "in [0.001, 1]"),
    ("Reference", {"heading_table_deg": ""}, "heading_table_deg", "at least one"),
    ("Reference", {"heading_table_deg": "5 30; 5 40"}, "heading_table_deg", "increasing"),
    ("Reference", {"heading_table_deg": "0 nan"}, "heading_table_deg", "finite"),
    ("Reference", {"speed_table": "0 -0.4"}, "speed_table", ">= 0"),
    ("Reference", {"heading_interpolation": "cubic"}, "heading_interpolation", "'linear'"),
    ("Reference", {"use_reference_model": True, "accel_max": 0.0}, "accel_max", "> 0"),
]


@pytest.mark.parametrize("name, params, variable, valid", BAD_PARAMETERS,
                         ids=[f"{n}-{v}-{i}" for i, (n, _, v, _) in enumerate(BAD_PARAMETERS)])
def test_bad_parameter_is_refused_with_fmi2error_naming_it(name, params, variable, valid):
    fmu = FmuUnderTest(fmu_path(name), **params)
    fmu.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as err:
        fmu.fmu.exitInitializationMode()
    assert err.value.status == FMI2_ERROR
    errors = [text for status, text in fmu.messages if status == FMI2_ERROR]
    assert any(f"'{variable}" in t and valid in t for t in errors), fmu.messages
    fmu.fmu.freeInstance()


BAD_INPUTS = [
    ("Plant", "delta_cmd", NAN), ("Plant", "U_cmd", INF), ("SMC", "psi", NAN), ("SMC", "U", -INF),
    ("PID", "r", NAN), ("Allocator", "tau_c", NAN), ("Allocator", "U", INF),
    ("RudderAllocator", "tau_c", NAN),
]


@pytest.mark.parametrize("name, variable, value", BAD_INPUTS)
def test_non_finite_input_is_refused_by_dostep_and_outputs_stay_finite(name, variable, value):
    fmu = FmuUnderTest(fmu_path(name)).initialize()
    fmu.step(0.01)  # one good step
    outputs = [v.name for v in fmu.md.modelVariables if v.causality == "output" and v.type == "Real"]
    before = {o: fmu.get(o) for o in outputs}
    fmu.set(**{variable: value})
    with pytest.raises(FMICallException) as err:
        fmu.fmu.doStep(currentCommunicationPoint=fmu.t, communicationStepSize=0.01)
    assert err.value.status == FMI2_ERROR
    assert any(f"input '{variable}'" in t and "finite" in t for s, t in fmu.messages if s == FMI2_ERROR)
    after = {o: fmu.get(o) for o in outputs}
    assert after == before and all(math.isfinite(v) for v in after.values())
    fmu.fmu.freeInstance()


def real_outputs_and_locals(fmu):
    return {v.name: fmu.get(v.name) for v in fmu.md.modelVariables
            if v.causality in ("output", "local") and v.type == "Real"}


def test_a_step_that_diverges_is_refused_and_the_host_keeps_reading_the_last_good_values():
    """A commanded speed of 1e200 m/s is a finite input, but the step overflows (b_rudder = N_uud
    U^2): the step is refused naming a variable that is not finite, and every value the host
    reads is still the one after the last good step, step after step."""
    fmu = FmuUnderTest(fmu_path("Plant")).initialize()
    fmu.step(0.01, delta_cmd=0.1)
    good = real_outputs_and_locals(fmu)
    assert good["delta"] > 0.0 and all(math.isfinite(v) for v in good.values())
    fmu.set(U_cmd=1e200)
    for attempt in range(2):
        with pytest.raises(FMICallException) as err:
            fmu.fmu.doStep(currentCommunicationPoint=fmu.t, communicationStepSize=0.01)
        assert err.value.status == FMI2_ERROR
        assert real_outputs_and_locals(fmu) == good
    refusals = [t for s, t in fmu.messages if s == FMI2_ERROR and "the model diverged" in t]
    assert len(refusals) == 2 and "the step was not taken" in refusals[0], fmu.messages
    name = refusals[0].split("made '", 1)[1].split("'", 1)[0]
    assert name in good, refusals[0]
    fmu.fmu.freeInstance()


@pytest.mark.parametrize("h", [0.0, -0.01, INF, NAN])
def test_a_step_size_that_is_not_positive_and_finite_is_refused(h):
    fmu = FmuUnderTest(fmu_path("SMC")).initialize()
    fmu.step(0.01, psi_d=0.1)
    before = real_outputs_and_locals(fmu)
    with pytest.raises(FMICallException) as err:
        fmu.fmu.doStep(currentCommunicationPoint=fmu.t, communicationStepSize=h)
    assert err.value.status == FMI2_ERROR
    assert any("step size" in t and "finite number > 0" in t for s, t in fmu.messages if s == FMI2_ERROR)
    assert real_outputs_and_locals(fmu) == before
    fmu.fmu.freeInstance()


def test_an_instance_refused_once_does_not_spoil_the_next_one():
    bad = FmuUnderTest(fmu_path("SMC"), phi=-1.0)
    bad.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        bad.fmu.exitInitializationMode()
    bad.fmu.freeInstance()
    good = FmuUnderTest(fmu_path("SMC")).initialize()
    good.step(0.01, psi=0.0, psi_d=0.1, U=0.4)
    assert good.get("tau_c") > 0.0
    good.close()
