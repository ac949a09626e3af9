"""OpenModelica's OMSimulator runs the FMUs and the exported SSP as they are, with the project's
answer: each FMU alone in OMSimulator's own Python venv (which has no numpy, no piqp) against
fmpy's ``simulate_fmu``, and scenario 3 from the exported SSP with its command line and its Python
API against the orchestrator's Jacobi run (OMSimulator's master steps every FMU from the previous
values, as Jacobi does). Skipped where OMSimulator is not installed: docs/interop.md says how to
build it and how to point ``OMSIMULATOR_HOME`` and ``OMSIMULATOR_PYTHON`` at it."""
from __future__ import annotations

import math

import numpy as np
import pytest

import orchestrator
from components import registry
from fmu_harness import ROOT, fmu_path
from orchestrator.cli import main
from orchestrator.export import omsimulator as oms

pytestmark = pytest.mark.skipif(bool(oms.available()), reason=f"OMSimulator: {oms.available()}")

SCENARIO3 = ROOT / "ssp" / "scenario3.json"
INPUTS = {f.name: f.alone for f in registry.FMUS}
DEG_TOLERANCE = 1e-9  # its CSV keeps 12 significant digits: about 1e-12 rad on a heading of 1 rad


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("omsimulator")
    ssp = d / "scenario3.ssp"
    assert main(["export-ssp", str(SCENARIO3), "-o", str(ssp)]) == 0
    jacobi = orchestrator.simulate(SCENARIO3, algorithm="jacobi", record=["plant.psi"])
    return d, ssp, jacobi


@pytest.mark.parametrize("name", list(INPUTS))
def test_each_fmu_alone_in_omsimulators_own_python_equals_fmpy(name, tmp_path):
    from fmpy import simulate_fmu
    out = tmp_path / f"{name}.csv"
    oms.run_api(oms.python(), fmu_path(name), out, "fmu", stop=10.0, inputs=INPUTS[name])
    t, signals = oms.read_result(out)
    theirs = simulate_fmu(str(fmu_path(name)), stop_time=10.0, step_size=0.01, output_interval=0.01,
                          start_values=INPUTS[name])
    assert np.allclose(t, theirs["time"], rtol=0, atol=1e-12)
    reals = [n for n in theirs.dtype.names[1:] if theirs[n].dtype.kind == "f"]
    assert reals
    for n in reals:  # the solver's iteration count, an Integer diagnostic, may differ at the last call
        assert np.allclose(signals[n], theirs[n], rtol=1e-10, atol=1e-12), n


def test_the_command_line_runs_the_exported_ssp_at_its_step(exported, tmp_path):
    d, ssp, jacobi = exported
    out = tmp_path / "cli.csv"
    oms.run_cli(oms.command_line(), ssp, out, stop=80.0, cwd=tmp_path)  # env -i: nothing set for the FMUs
    t, signals = oms.read_result(out)
    assert len(t) == 8001 and t[1] == pytest.approx(0.01)  # the step from the SSP's oms:FixedStepMaster
    err = np.max(np.abs(signals["plant.psi"] - jacobi["plant.psi"]))
    assert math.degrees(err) <= DEG_TOLERANCE
    assert math.degrees(signals["plant.psi"][-1]) == pytest.approx(-60.41, abs=0.01)  # the tables arrived


def test_the_python_api_runs_the_exported_ssp_with_every_parameter(exported, tmp_path):
    """Nothing but the step is given: the tables reach the Reference as numbers. OMSimulator
    v3.0.0-114's Python SSP reader takes no step of a co-simulation system from any annotation
    (docs/interop.md), so the step is set as its users set it, after instantiate()."""
    d, ssp, jacobi = exported
    out = tmp_path / "api.csv"
    oms.run_api(oms.python(), ssp, out, "ssp", step=0.01, cwd=tmp_path)
    t, signals = oms.read_result(out)
    assert len(t) == 8001
    assert math.degrees(np.max(np.abs(signals["plant.psi"] - jacobi["plant.psi"]))) <= DEG_TOLERANCE
