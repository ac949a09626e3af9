"""Logs as CSV and Parquet, the log interval and signal choice, ``convert``, and one FMU run alone
(``run X.fmu``), against the API's values, fmpy's ``simulate_fmu`` and what the files must refuse."""
from __future__ import annotations

import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import orchestrator
from fmu_harness import ROOT, fmu_path
from orchestrator import Manipulator
from orchestrator.cli import main

SCENARIO3 = ROOT / "ssp" / "scenario3.json"


@pytest.fixture(scope="module")
def reference_run():
    """Every signal of scenario 3 for 20 s, in memory: what the files must hold."""
    result = orchestrator.simulate(SCENARIO3, stop_time=20)
    assert result.completed
    # every value finite: the comparisons below are exact, with no NaN that could equal a NaN
    assert all(np.isfinite(v).all() for v in result.signals.values())
    return result


def _csv(path) -> pd.DataFrame:
    # pandas' default float parser is exact since 2.0 ("round_trip" is deprecated for that reason)
    return pd.read_csv(path)


def test_a_system_run_to_csv_holds_the_apis_values_bit_for_bit(tmp_path, reference_run):
    out = tmp_path / "s3.csv"
    assert main(["run", str(SCENARIO3), "--stop-time", "20", "-o", str(out), "-q"]) == 0
    table = _csv(out)
    assert list(table.columns) == ["time", *reference_run.signals]
    assert np.array_equal(table["time"].to_numpy(), reference_run.time)
    for name, values in reference_run.signals.items():
        assert np.array_equal(table[name].to_numpy(), values), name


def test_parquet_holds_the_same_values_and_the_units(tmp_path, reference_run):
    out = tmp_path / "s3.parquet"
    result = orchestrator.simulate(SCENARIO3, stop_time=20, output=out, record=None)
    assert result.completed and result.output == out
    table = pq.read_table(out)
    for name, values in reference_run.signals.items():
        assert np.array_equal(table.column(name).to_numpy(), values), name
    assert table.schema.field("plant.psi").metadata[b"unit"] == b"rad"


def test_the_output_interval_keeps_every_kth_step_and_the_last(tmp_path, reference_run):
    out = tmp_path / "thin.csv"
    # 2000 steps, every 300th: k = 0, 300, ..., 1800, and 2000 (the last)
    assert main(["run", str(SCENARIO3), "--stop-time", "20", "-o", str(out), "-q", "--output-interval", "300"]) == 0
    table = _csv(out)
    rows = [*range(0, 2001, 300), 2000]
    assert np.array_equal(table["time"].to_numpy(), reference_run.time[rows])
    assert np.array_equal(table["plant.psi"].to_numpy(), reference_run["plant.psi"][rows])
    mcap = tmp_path / "thin.mcap"
    assert main(["run", str(SCENARIO3), "--stop-time", "20", "-o", str(mcap), "-q", "--output-interval", "300"]) == 0
    from orchestrator.records.logs import read_channels
    assert np.array_equal(read_channels(mcap, ["/plant"])["/plant"]["psi"], reference_run["plant.psi"][rows])


def test_signals_choose_the_columns_and_a_whole_component(tmp_path, reference_run):
    out = tmp_path / "some.csv"
    assert main(["run", str(SCENARIO3), "--stop-time", "20", "-o", str(out), "-q",
                 "--signals", "plant.psi", "allocator.*"]) == 0
    table = _csv(out)
    allocator = [n for n in reference_run.signals if n.startswith("allocator.")]
    assert sorted(table.columns) == sorted(["time", "plant.psi", *allocator])
    assert np.array_equal(table["allocator.delta_cmd"].to_numpy(), reference_run["allocator.delta_cmd"])


def test_convert_turns_a_log_into_the_same_table(tmp_path, reference_run):
    log = tmp_path / "s3.mcap"
    assert main(["run", str(SCENARIO3), "--stop-time", "20", "-o", str(log), "-q"]) == 0
    out = tmp_path / "s3.csv"
    assert main(["convert", str(log), "-o", str(out)]) == 0
    table = _csv(out)
    for name, values in reference_run.signals.items():
        assert np.array_equal(table[name].to_numpy(), values), name
    # the log stamps time in integer nanoseconds
    assert np.allclose(table["time"].to_numpy(), reference_run.time, rtol=0, atol=1e-9)
    picked = tmp_path / "psi.parquet"
    assert main(["convert", str(log), "-o", str(picked), "--signals", "plant.psi"]) == 0
    assert pq.read_table(picked).column_names == ["time", "plant.psi"]


def test_outputs_are_refused_with_what_would_be_valid(tmp_path, capsys):
    assert main(["run", str(SCENARIO3), "-o", str(tmp_path / "run.txt"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "run.txt" in err and ".mcap, .csv, .parquet" in err
    log = tmp_path / "s.mcap"
    assert main(["run", str(SCENARIO3), "--stop-time", "1", "-o", str(log), "-q"]) == 0
    assert main(["convert", str(log), "-o", str(tmp_path / "x.csv"), "--signals", "plant.nope"]) == 2
    assert "plant.nope" in capsys.readouterr().err
    assert main(["convert", str(log), "-o", str(tmp_path / "again.mcap")]) == 2
    mine = tmp_path / "notes.csv"
    mine.write_text("a,b\n1,2\n")  # not a table of this tool: left alone
    assert main(["run", str(SCENARIO3), "--stop-time", "1", "-o", str(mine), "-q"]) == 2
    assert mine.read_text() == "a,b\n1,2\n"
    with pytest.raises(orchestrator.InvalidSystem, match="output_interval"):
        orchestrator.simulate(SCENARIO3, stop_time=1, output_interval=0)


class _FailAt(Manipulator):
    def __init__(self, at):
        self.at = at

    def step_commencing(self, t, inputs, log):
        if t >= self.at:
            raise RuntimeError("a fault injected at t = 1 s")


def test_a_failed_run_still_writes_the_rows_before_the_fault(tmp_path):
    out = tmp_path / "cut.csv"
    result = orchestrator.simulate(SCENARIO3, stop_time=5, output=out, manipulators=[_FailAt(1.0)])
    assert not result.completed and "injected" in result.reason
    table = _csv(out)
    assert 90 <= len(table) <= 102 and table["time"].iloc[-1] < 1.0 + 1e-9
    assert not list(tmp_path.glob("*.partial"))


# --- one FMU alone --------------------------------------------------------------------------

def test_one_fmu_alone_equals_fmpys_simulate_fmu(tmp_path):
    from fmpy import simulate_fmu
    out = tmp_path / "p.csv"
    assert main(["run", str(fmu_path("Plant")), "--stop-time", "5", "--set", "delta_cmd=0.1", "-o", str(out), "-q"]) == 0
    ours = _csv(out)
    theirs = simulate_fmu(str(fmu_path("Plant")), stop_time=5, step_size=0.01, output_interval=0.01,
                          start_values={"delta_cmd": 0.1}, fmi_type="CoSimulation")
    assert len(ours) == len(theirs) == 501
    assert np.array_equal(ours["time"].to_numpy(), np.round(theirs["time"], 12)) or \
        np.allclose(ours["time"].to_numpy(), theirs["time"], rtol=0, atol=1e-12)
    assert ours["Plant.delta_cmd"].eq(0.1).all()
    for name in theirs.dtype.names[1:]:
        # fmpy steps by differences of its grid, start + n h, which differ from h in the last
        # bits; the orchestrator steps by h: equal to round-off, not bit for bit
        assert np.allclose(ours[f"Plant.{name}"].to_numpy(), theirs[name], rtol=1e-12, atol=1e-13), name
    assert abs(theirs["psi"][-1]) > 1e-3  # the rudder turned the hull: the input was applied


def test_one_fmu_alone_uses_its_default_experiment_and_names_what_is_missing(tmp_path, capsys):
    log = tmp_path / "ref.mcap"
    assert main(["run", str(fmu_path("Reference")), "-o", str(log), "-q"]) == 0
    from orchestrator.records.logs import info
    assert info(log)["end_s"] == pytest.approx(80.0)  # its DefaultExperiment: 0..80 s at 0.01 s
    bare = tmp_path / "Plant.fmu"
    with zipfile.ZipFile(fmu_path("Plant")) as src, zipfile.ZipFile(bare, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                start = text.index("<DefaultExperiment")
                text = text[:start] + text[text.index("/>", start) + 2:]
                data = text.encode()
            dst.writestr(item, data)
    assert main(["run", str(bare), "-o", str(tmp_path / "x.csv"), "-q"]) == 2
    assert "--stop-time" in capsys.readouterr().err
    # without a stepSize the step is the one fmpy's simulate_fmu takes, its output interval:
    # 4 s -> 5 ms (800 steps), 400 s -> 0.5 s (800 steps); fmpy itself is the expectation
    from fmpy import simulate_fmu
    for stop in (4.0, 400.0):
        result = orchestrator.simulate(bare, stop_time=stop, record=["Plant.psi"])
        assert result.completed and result.steps == len(simulate_fmu(str(bare), stop_time=stop)) - 1 == 800
    assert main(["run", str(bare), "--stop-time", "1", "--set", "Plant.delta_cmd", "-q"]) == 2
    assert "variable=value" in capsys.readouterr().err
    assert main(["run", str(bare), "--stop-time", "1", "--set", "nope=1", "-q", "-o", str(tmp_path / "y.csv")]) == 2
    assert "nope" in capsys.readouterr().err


def test_the_containers_documented_fmpy_command_writes_its_result(tmp_path):
    """docs/interop.md's `fmpy simulate ... --output-file` on the exported loop writes a table
    whose heading is the orchestrator's Jacobi run's."""
    pytest.importorskip("fmu_manipulation_toolbox")
    loop = tmp_path / "loop.fmu"
    assert main(["export-container", str(SCENARIO3), "-o", str(loop)]) == 0
    out = tmp_path / "loop.csv"
    fmpy = [str(Path(sys.executable).with_name("fmpy"))]  # the command the page gives
    r = subprocess.run(fmpy + ["simulate", str(loop), "--stop-time", "20", "--output-interval", "0.01",
                               "--output-file", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    table = _csv(out)
    jacobi = orchestrator.simulate(SCENARIO3, stop_time=20, algorithm="jacobi", record=["plant.psi"])
    assert np.array_equal(table["psi"].to_numpy(), jacobi["plant.psi"])
    assert math.isclose(table["time"].iloc[-1], 20.0)
