"""Round 3 of hardening (issue 31): numeric options that refuse NaN and infinity by name, the
right cause named for an FMU of another FMI version, and an FMU's own last error on the terminal
of a run that writes no MCAP log."""
from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest

from fmu_harness import ROOT, fmu_path

FMI3_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="M" instantiationToken="{x}">
  <CoSimulation modelIdentifier="M"/>
  <ModelVariables><Float64 name="time" valueReference="0" causality="independent" variability="continuous"/></ModelVariables>
  <ModelStructure/>
</fmiModelDescription>
"""


def _cli(*args, module="orchestrator"):
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.parametrize("option, value", [("--step", "nan"), ("--stop-time", "nan"), ("--stop-time", "inf"),
                                           ("--step", "-inf")])
def test_a_numeric_option_refuses_nan_and_infinity_naming_the_option(option, value, tmp_path):
    run = _cli("run", fmu_path("Plant"), f"{option}={value}", "-q", "-o", tmp_path / "x.csv")
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert f"argument {option}: {value}: valid is a finite number (not NaN or infinity)" in run.stderr
    assert not (tmp_path / "x.csv").exists()


def test_the_study_s_numeric_options_refuse_nan_too():
    run = _cli("bound", "--speed", "nan", module="auv_study")
    assert run.returncode == 2 and "argument --speed: nan: valid is a finite number" in run.stderr
    steps = _cli("run", fmu_path("Plant"), "--max-steps", "0", "-q")
    assert steps.returncode == 2 and "argument --max-steps: 0: valid is a whole number >= 1" in steps.stderr


def test_an_fmi3_fmu_is_named_as_such_not_as_one_without_a_binary(tmp_path):
    fmu = tmp_path / "M.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", FMI3_DESCRIPTION)
    run = _cli("run", fmu, "--stop-time", "1", "-q", "-o", tmp_path / "x.csv")
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "it is an FMI 3.0 FMU (co-simulation); this master runs FMI 2.0 co-simulation FMUs" in run.stderr
    assert "no binary for this platform" not in run.stderr


def test_a_run_to_csv_puts_the_fmu_s_own_reason_for_a_failed_instantiation_on_the_terminal(tmp_path):
    bad = tmp_path / "Bad.fmu"
    with zipfile.ZipFile(fmu_path("Plant")) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, b"no_such_model_module" if item.filename == "resources/slavemodule.txt" else data)
    run = _cli("run", bad, "--stop-time", "1", "-q", "-o", tmp_path / "x.csv")
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert "fmi2Instantiate failed for" in run.stderr
    assert "No module named 'no_such_model_module'" in run.stderr, run.stderr


@pytest.mark.parametrize("fmu, said", [("../fmus/Pl\u0000ant.fmu", "the path holds a NUL byte"),
                                       ("x" * 5000 + ".fmu", "the path is 5004 bytes long")])
def test_an_fmu_path_no_file_can_have_is_a_problem_named_not_a_traceback(tmp_path, fmu, said):
    import json
    doc = json.loads((ROOT / "ssp" / "scenario1.json").read_text())
    doc["components"][0]["fmu"] = fmu
    system = tmp_path / "system.json"
    system.write_text(json.dumps(doc))
    for command in (["validate", system], ["run", system, "-q", "-o", tmp_path / "x.csv"]):
        run = _cli(*command)
        assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr[-2000:]
        assert f"$.components[0].fmu: {said}" in run.stderr


def test_the_summary_of_a_run_to_a_table_has_no_stray_comma(tmp_path):
    run = _cli("run", fmu_path("Plant"), "--stop-time", "0.5", "-o", tmp_path / "p.csv")
    assert run.returncode == 0, run.stderr
    line = next(l for l in run.stdout.splitlines() if "real time)" in l)
    assert line.endswith(f"real time) -> {tmp_path / 'p.csv'}"), line


def test_one_fmu_without_a_step_size_steps_as_fmpy_s_simulate_fmu_does(tmp_path):
    """fmpy steps a co-simulation FMU without a DefaultExperiment stepSize by its own output
    interval (500 to 1000 steps of a round size): `run X.fmu` takes the same step, so the two agree."""
    import re
    import numpy as np
    import pandas as pd
    from fmpy import simulate_fmu
    fmu = tmp_path / "NoStep.fmu"
    with zipfile.ZipFile(fmu_path("Plant")) as src, zipfile.ZipFile(fmu, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'\s+stepSize="[^"]*"', b"", data)
                assert b"stepSize" not in data
            dst.writestr(item, data)
    for stop in (7.0, 3.0, 130.0):
        out = tmp_path / f"run{stop:g}.csv"
        run = _cli("run", fmu, "--stop-time", stop, "--set", "delta_cmd=0.1", "-q", "-o", out)
        assert run.returncode == 0, run.stderr
        ours = pd.read_csv(out)
        theirs = simulate_fmu(str(fmu), stop_time=stop, start_values={"delta_cmd": 0.1})
        assert len(ours) == len(theirs), (stop, len(ours), len(theirs))
        assert np.allclose(ours["time"], theirs["time"], rtol=1e-12, atol=1e-12)
        assert np.allclose(ours["Plant.psi"], theirs["psi"], rtol=1e-9, atol=1e-12), stop
