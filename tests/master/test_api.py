"""The Python API: orchestrator.simulate, load, check, System.with_parameters, Result, and the
observer and manipulator interfaces, against the command line and the plant's own equations."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import orchestrator
from fmu_harness import ROOT
from orchestrator import InvalidSystem, Manipulator, Observer
from orchestrator.cli import main
from orchestrator.records.logs import read_channels
from orchestrator.systems.model import Endpoint

SCENARIO3 = ROOT / "ssp" / "scenario3.json"


@pytest.fixture(scope="module")
def scenario3():
    return orchestrator.check(orchestrator.load(SCENARIO3), build=True)


def test_api_and_command_line_give_identical_values_for_every_signal(tmp_path):
    out = tmp_path / "cli.mcap"
    assert main(["run", str(SCENARIO3), "-o", str(out), "-q", "--stop-time", "40",
                 "--set", "controller.lambda=1.5"]) == 0
    logged = read_channels(out)
    result = orchestrator.simulate(SCENARIO3, stop_time=40, parameters={"controller.lambda": 1.5})
    assert result.completed and result.steps == 4000
    compared = 0
    for topic, columns in logged.items():
        if topic == "/log":
            continue
        for variable, values in columns.items():
            if variable == "t":
                # The log stamps in integer ns.
                assert np.array_equal(np.asarray(values), [round(t * 1e9) / 1e9 for t in result.time])
                continue
            mine = result[f"{topic[1:]}.{variable}"]
            assert np.array_equal(np.asarray(values, dtype=float), mine), f"{topic}.{variable}"
            compared += 1
    assert compared >= 40  # every input, output and local of the four components


def test_with_parameters_returns_a_new_system_and_the_change_acts_as_the_model_says(scenario3):
    # The rudder's effectiveness is b_rudder = 0.5 rho L^3 N'_delta U^2 (docs/physics-corrections.md).
    changed = scenario3.with_parameters({"plant.Nprime_delta": 0.01, "plant.rho": 1000.0})
    assert "Nprime_delta" not in scenario3.component("plant").parameters
    assert changed.component("plant").parameters["Nprime_delta"] == 0.01
    assert changed.overrides["set"] == {"plant.Nprime_delta": 0.01, "plant.rho": 1000.0}
    result = orchestrator.simulate(changed, stop_time=2.0, record=["plant.b_rudder", "plant.U"])
    L = 1.8  # the plant's default hull length
    expected = 0.5 * 1000.0 * L ** 3 * 0.01 * result["plant.U"] ** 2
    assert np.allclose(result["plant.b_rudder"], expected, rtol=1e-12, atol=0)
    nominal = orchestrator.simulate(scenario3, stop_time=2.0, record=["plant.b_rudder"])
    assert nominal["plant.b_rudder"][0] == pytest.approx(0.5 * 1026.0 * L ** 3 * 0.00505 * 0.4 ** 2, rel=1e-12)


def test_result_has_units_causality_and_converts_to_pandas_and_numpy(scenario3):
    result = orchestrator.simulate(scenario3, stop_time=1.0, record=["plant.psi", "controller.tau_c"])
    assert list(result.signals) == ["plant.psi", "controller.tau_c"]
    assert result.units == {"plant.psi": "rad", "controller.tau_c": "N.m"}
    assert result.causality == {"plant.psi": "output", "controller.tau_c": "output"}
    assert result.time[0] == 0.0 and result.time[-1] == pytest.approx(1.0) and len(result.time) == 101
    assert result["plant.psi"].dtype == np.float64
    frame = result.to_pandas()
    assert list(frame.columns) == ["plant.psi", "controller.tau_c"] and frame.index.name == "time"
    assert np.array_equal(frame["plant.psi"].to_numpy(), result["plant.psi"])
    rows = result.to_structured()
    assert rows.dtype.names == ("time", "plant.psi", "controller.tau_c")
    assert np.array_equal(rows["controller.tau_c"], result["controller.tau_c"])
    assert result.parameters["plant.m33"] == pytest.approx(50.0)
    with pytest.raises(KeyError, match="was not recorded"):
        result["plant.r"]
    nothing = orchestrator.simulate(scenario3, stop_time=1.0, record=None)
    assert nothing.completed and nothing.signals == {}


def test_invalid_input_raises_one_exception_type_with_the_problems_validate_prints(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(SCENARIO3.read_text().replace('"step": 0.01', '"step": 0.03')
                   .replace("../fmus/", str(ROOT / "fmus") + "/"))
    with pytest.raises(InvalidSystem) as err:
        orchestrator.simulate(bad)
    assert main(["validate", str(bad)]) == 2
    printed = [line[len("error: "):] for line in capsys.readouterr().err.splitlines() if line.startswith("error: ")]
    assert printed == err.value.problems.errors and "does not divide" in printed[0]
    with pytest.raises(InvalidSystem, match="has no variable 'lambd'"):
        orchestrator.simulate(SCENARIO3, parameters={"controller.lambd": 1.0})
    with pytest.raises(InvalidSystem, match="unknown component 'controler'"):
        orchestrator.load(SCENARIO3).with_parameters({"controler.lambda": 1.0})


def test_a_refusal_is_a_failed_result_with_the_fmu_s_reason(scenario3):
    # A String parameter's valid values are not in the model description: the FMU itself refuses.
    result = orchestrator.simulate(scenario3, parameters={"controller.switching": "cubic"}, record=None)
    assert not result.completed and result.exit_code == 1 and result.steps == 0
    assert "fmi2ExitInitializationMode" in result.reason and "'switching' = 'cubic'" in result.reason
    assert any(comp == "controller" and status == 3 for _, comp, status, _ in result.log)


class CountingObserver(Observer):
    def __init__(self):
        self.events, self.steps, self.psi = [], 0, []

    def signals(self):
        return {"plant.psi"}

    def started(self, run):
        self.events.append("started")
        view = run.components["plant"]
        self.psi_array = view.arrays[0]
        self.psi_index = [v.name for v in view.variables].index("psi")
        assert "plant" in run.order and run.algorithm == "gauss-seidel"

    def initialized(self, run):
        self.events.append("initialized")

    def stepped(self, k, t):
        self.steps += 1
        self.psi.append(self.psi_array[self.psi_index])

    def finished(self, result):
        self.events.append("finished")


class StuckRudder(Manipulator):
    """From 1 s on, the plant's rudder command is held at 0.1 rad."""

    def exposed(self):
        return [Endpoint("plant", "delta_cmd")]

    def step_commencing(self, t, inputs, log):
        if t >= 1.0 - 1e-12 and not getattr(self, "done", False):
            inputs.set(Endpoint("plant", "delta_cmd"), 0.1)
            log("rudder stuck")
            self.done = True


def test_observers_and_manipulators_act_only_through_their_interfaces(scenario3):
    obs = CountingObserver()
    result = orchestrator.simulate(scenario3, stop_time=3.0, observers=[obs], manipulators=[StuckRudder()],
                                   record=["plant.psi", "plant.delta_cmd", "allocator.delta_cmd"])
    assert obs.events == ["started", "initialized", "finished"] and obs.steps == 301
    assert np.array_equal(np.asarray(obs.psi), result["plant.psi"])
    t, held, commanded = result.time, result["plant.delta_cmd"], result["allocator.delta_cmd"]
    # The input the plant reads is the allocator's command until 1 s, then 0.1 rad.
    assert np.all(held[t > 1.0 + 1e-9] == 0.1)
    early = (t > 0) & (t < 1.0 - 1e-9)
    assert np.array_equal(held[early], commanded[early])
    assert any(text == "rudder stuck" for _, _, _, text in result.log)


def test_a_thousand_runs_in_one_process_keep_memory_flat(tmp_path):
    script = tmp_path / "loop.py"
    script.write_text(f"""
import resource, orchestrator
system = orchestrator.check(orchestrator.load({str(SCENARIO3)!r}).with_experiment(stop=0.2))
def rss():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
for i in range(1000):
    r = orchestrator.simulate(system, record=["plant.psi"])
    assert r.completed, r.reason
    if i == 99:
        after_100 = rss()
print(rss() - after_100)
""")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    growth_mb = float(r.stdout.strip().splitlines()[-1])
    # About 6 MB per 1000 runs: pythonfmu 0.7's instantiation leaks ~1.3 kB (docs/architecture.md).
    assert growth_mb < 20.0, growth_mb
