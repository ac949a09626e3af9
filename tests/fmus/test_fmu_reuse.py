"""The FMUs used as fmpy users use them (the C host's misuse is in tests/fmus/test_c_host.py): an
instance reset and run again gives the same run; a refusal made in a worker process reaches the
caller whole."""
from __future__ import annotations

from pathlib import Path

import pytest

import orchestrator
from components import FMU_NAMES


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmi2reset_gives_the_same_run_again_in_fmpy(name):
    """fmpy's parameter variation resets an instance between runs: the same run after fmi2Reset."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmu_harness import fmu_path
    path = str(fmu_path(name))
    md = read_model_description(path)
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="reset")
    fmu.instantiate()
    runs = []
    for attempt in range(2):
        if attempt:
            fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        values = []
        for k in range(50):
            fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
            values.append(fmu.getReal(outputs))
        runs.append(values)
    fmu.terminate()
    fmu.freeInstance()
    assert runs[0] == runs[1]


def test_refusals_survive_the_trip_back_from_a_worker_process():
    """A worker's InvalidSystem or ParameterError reaches the caller whole (pickled by the process
    pool of reproduce and by Dask)."""
    import pickle
    from components.models.physics import ParameterError
    from orchestrator.errors import Problems
    problems = Problems(Path("x.json"))
    problems.error("$.experiment.step", "bad")
    err = pickle.loads(pickle.dumps(orchestrator.InvalidSystem(problems)))
    assert isinstance(err, orchestrator.InvalidSystem) and err.problems.errors == problems.errors
    again = pickle.loads(pickle.dumps(ParameterError("lambda", -1.0, "> 0")))
    assert str(again) == "parameter 'lambda' = -1.0 is invalid: valid is > 0" and again.name == "lambda"
