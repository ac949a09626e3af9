"""FMI 2.0's co-simulation state machine (the standard's section 4.2.4): which call is allowed in
which state, and which variable may be set in which, checked against the standard's table on the
plant FMU, in process and out of process (the same answers and the same words)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from fmu_harness import ROOT, fmu_path

HOST = ROOT / "tests" / "hosts" / "state_machine.py"

# (call, allowed by the standard in that state): the expectation, written from the standard's table
EXPECTED = [
    ("get before init", False),                   # fmi2GetReal: not in 'instantiated'
    ("setup", True),
    ("set parameter instantiated", True),         # a parameter (initial exact) before initialization
    ("enter", True),
    ("enter again", False),                       # fmi2EnterInitializationMode: 'instantiated' only
    ("exit", True),
    ("setup in step mode", False),                # fmi2SetupExperiment: 'instantiated' only
    ("set fixed parameter in step mode", False),  # step mode: inputs and tunable parameters only
    ("parameter unchanged", True),
    ("set output", False),
    ("set input", True),
    ("step", True),
    ("step back in time", False),                 # canGetAndSetFMUstate false: no going back
    ("step skipping ahead", False),
    ("step on", True),
    ("terminate", True),
    ("set input after terminate", False),
    ("step after terminate", False),
    ("get after terminate", True),                # fmi2GetReal is allowed in 'terminated'
    ("reset", True),
    ("setup after reset", True),
    ("enter after reset", True),
]


def walk(env_extra):
    env = {k: v for k, v in os.environ.items() if k != "FMU_OUT_OF_PROCESS"}
    run = subprocess.run([sys.executable, str(HOST), str(fmu_path("Plant"))], env={**env, **env_extra},
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout)


@pytest.fixture(scope="module")
def in_process():
    return walk({})


def test_each_call_is_allowed_or_refused_as_the_standard_says(in_process):
    assert [label for label, *_ in in_process] == [label for label, _ in EXPECTED]
    for (label, status, value, said), (_, allowed) in zip(in_process, EXPECTED):
        assert (status == "ok") == allowed, (label, status, said)
        if not allowed:
            assert status == "refused 3" and len(said) == 1 and said[0].startswith("sm: "), (label, said)
    by_label = {label: (status, value, said) for label, status, value, said in in_process}
    assert by_label["parameter unchanged"][1] == [4.0]  # the refused set changed nothing
    assert "'T_U' cannot be set in the state 'step mode'" in by_label["set fixed parameter in step mode"][2][0]
    assert "not where the last step ended (0.01 s)" in by_label["step back in time"][2][0]
    assert "not allowed in the state 'terminated'" in by_label["step after terminate"][2][0]


def test_out_of_process_answers_the_same_in_the_same_words(in_process):
    assert walk({"FMU_OUT_OF_PROCESS": "1"}) == in_process
