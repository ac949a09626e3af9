"""Every FMU against two third-party checkers, the metadata a tool shows, and a run in fmpy alone."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

import build_fmus
from fmu_harness import fmu_path

NAMES = build_fmus.FMU_NAMES


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validation_reports_no_problem(name):
    assert validate_fmu(str(fmu_path(name))) == []


def _fmutool() -> str:
    exe = Path(sys.executable).with_name("fmutool")
    return str(exe) if exe.exists() else (shutil.which("fmutool") or "fmutool")


@pytest.mark.parametrize("name", NAMES)
def test_fmu_manipulation_toolbox_check_passes(name):
    result = subprocess.run([_fmutool(), "-input", str(fmu_path(name)), "-check"],
                            capture_output=True, text=True, timeout=120)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "No semantic error" in output or "compliant" in output, output


@pytest.mark.parametrize("name", NAMES)
def test_model_and_variables_are_documented_with_units(name):
    md = read_model_description(str(fmu_path(name)))
    for field in ("description", "author", "version", "license"):
        assert getattr(md, field), f"{name}: model has no {field}"
    de = md.defaultExperiment
    assert de is not None and de.stopTime and de.stepSize
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, f"{name}.{v.name} has no description"
        if v.type == "Real":
            assert v.unit in units, f"{name}.{v.name}: unit {v.unit!r} not in UnitDefinitions"


def test_angles_declare_radians_with_a_degree_display_unit():
    md = read_model_description(str(fmu_path("Plant")))
    rad = next(u for u in md.unitDefinitions if u.name == "rad")
    assert rad.baseUnit.rad == 1
    assert [(d.name, round(d.factor, 6)) for d in rad.displayUnits] == [("deg", 57.29578)]
    psi = next(v for v in md.modelVariables if v.name == "psi")
    assert psi.unit == "rad"


def test_outputs_declare_no_direct_feedthrough():
    # Outputs change only in doStep: an empty dependency list, not "depends on every input".
    for name in NAMES:
        md = read_model_description(str(fmu_path(name)))
        for unknown in md.outputs:
            assert unknown.dependencies == [], f"{name}.{unknown.variable.name}"


def test_plant_runs_alone_in_simulate_fmu_with_structured_inputs():
    # fmpy interpolates between rows; the repeated time makes the rudder command a step at 5 s.
    inputs = np.array([(0.0, 0.0, 0.0, 0.4), (5.0, 0.0, 0.0, 0.4), (5.0, 0.2, 0.0, 0.4)],
                      dtype=[("time", float), ("delta_cmd", float), ("u_bow_cmd", float), ("U_cmd", float)])
    result = simulate_fmu(str(fmu_path("Plant")), stop_time=10.0, step_size=0.01, input=inputs,
                          output=["psi", "delta"], start_values={"A_d": 0.0})
    before, after = result[result["time"] < 5.0], result[result["time"] > 6.0]
    assert np.all(before["psi"] == 0.0) and np.all(before["delta"] == 0.0)
    assert after["delta"][-1] == pytest.approx(0.2, abs=1e-6)
    assert after["psi"][-1] > 0.0  # positive rudder gives positive yaw


@pytest.mark.parametrize("name", [n for n in NAMES if n != "Plant"])  # (the plant's own test is above)
def test_every_fmu_runs_alone_in_simulate_fmu(name):
    md = read_model_description(str(fmu_path(name)))
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    if names:
        inputs = np.zeros(2, dtype=[("time", float)] + [(n, float) for n in names])
        inputs["time"] = [0.0, 1.0]
        for n in names:
            inputs[n] = 0.4 if n == "U" else (0.3 if n in ("psi_d", "tau_c") else 0.0)
    else:
        inputs = None
    result = simulate_fmu(str(fmu_path(name)), stop_time=1.0, step_size=0.01, input=inputs)
    assert len(result) > 10
    for field in result.dtype.names:
        assert np.all(np.isfinite(result[field].astype(float))), field


@pytest.mark.parametrize("name", NAMES)
def test_status_variable_has_value_reference_zero_for_the_status_shim(name):
    md = read_model_description(str(fmu_path(name)))
    status = next(v for v in md.modelVariables if v.valueReference == 0 and v.type == "Integer")
    assert status.name == "fmi_status"
