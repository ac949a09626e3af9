"""Round 3 of hardening (issue 31): numeric options that refuse NaN and infinity by name, the
right cause named for an FMU of another FMI version, and an FMU's own last error on the terminal
of a run that writes no MCAP log."""
from __future__ import annotations

import subprocess
import sys
import zipfile

import numpy as np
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


def _foreign_mcap(path):
    """An MCAP log as another tool writes it: JSON messages with optional keys, a text field, and
    two channels sampled at different times."""
    import json as _json
    from mcap.writer import Writer
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        schema = w.register_schema("Reading", "jsonschema", _json.dumps({"type": "object"}).encode())
        sensor = w.register_channel("/sensor", "json", schema)
        other = w.register_channel("/other", "json", schema)
        for t, msg, channel in ((0.0, {"a": 1.0, "b": 2.0}, sensor), (0.5, {"v": 5.0}, other),
                                (1.0, {"a": 3.0}, sensor), (2.0, {"b": 4.0, "note": "x"}, sensor)):
            w.add_message(channel, log_time=int(t * 1e9), data=_json.dumps(msg).encode(), publish_time=int(t * 1e9))
        w.finish()


def test_convert_takes_another_tool_s_log_with_optional_keys_and_times_apart(tmp_path):
    import math
    import pandas as pd
    log, table = tmp_path / "theirs.mcap", tmp_path / "theirs.csv"
    _foreign_mcap(log)
    run = _cli("convert", log, "-o", table)
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    got = pd.read_csv(table)
    assert list(got["time"]) == [0.0, 0.5, 1.0, 2.0]
    nan = math.nan
    for column, expected in (("sensor.a", [1.0, nan, 3.0, nan]), ("sensor.b", [2.0, nan, nan, 4.0]),
                             ("other.v", [nan, 5.0, nan, nan])):
        assert [None if math.isnan(x) else x for x in got[column]] == [None if math.isnan(x) else x for x in expected]
    assert "sensor.note" not in got.columns  # text is no table column


def test_a_log_recovered_after_kill_9_converts(tmp_path):
    import os
    import signal
    import time
    import pandas as pd
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(ROOT / "ssp" / "scenario3.json"), "-o",
                             str(out), "--stop-time", "100000", "-q"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    partial = out.with_name(f"{out.name}.{proc.pid}.partial")
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (partial.exists() and partial.stat().st_size > 400_000):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    fixed, table = tmp_path / "fixed.mcap", tmp_path / "fixed.csv"
    assert _cli("recover", partial, "-o", fixed).returncode == 0
    run = _cli("convert", fixed, "-o", table)
    assert run.returncode == 0, run.stderr
    got = pd.read_csv(table)
    assert len(got) > 100 and got["time"].is_monotonic_increasing
    complete = got.dropna()
    assert len(got) - len(complete) <= 1  # only the last step may be cut between channels
    assert (complete["time"].diff().dropna().round(9) == 0.01).all()


def _scenario1_with(tmp_path, **output):
    """scenario 1 with absolute FMU paths and the given output section, written in tmp_path."""
    import json
    doc = json.loads((ROOT / "ssp" / "scenario1.json").read_text())
    for c in doc["components"]:
        c["fmu"] = str((ROOT / "ssp" / c["fmu"]).resolve())
    doc["output"] = output
    path = tmp_path / f"scenario1_{'_'.join(map(str, output.values())) or 'plain'}.json"
    path.write_text(json.dumps(doc))
    return path


def test_a_campaign_s_metrics_read_every_step_whatever_the_log_keeps(tmp_path):
    """output_interval thins the log only: ripple, settling and max of every 7th step differ from
    every step's (the independent expectation is the same campaign logged at every step)."""
    import json
    from orchestrator import campaigns
    metrics = [
        {"name": "r_max", "kind": "max", "signal": "plant.r"},
        {"name": "ripple_deg", "kind": "ripple", "signal": "plant.psi", "reference": "reference.psi_d",
         "window": "2 s", "unit": "deg"},
        {"name": "settle_s", "kind": "settling_time", "signal": "plant.psi", "reference": "reference.psi_d",
         "band": "0.5 deg", "hold": "1 s"},
        {"name": "delta_tv", "kind": "total_variation", "signal": "allocator.delta_cmd", "limit": "30 deg"},
    ]
    rows = {}
    for every in (1, 7):
        system = _scenario1_with(tmp_path, output_interval=every)
        doc = {"name": f"every{every}", "system": str(system), "stop_time": 12.0,
               "factors": {"turn_deg": {"values": [20.0, 35.0]}},
               "set": {"reference.heading_table_deg": "0 {turn_deg}"},
               "design": {"type": "grid"}, "metrics": metrics, "keep_logs": "none"}
        spec = tmp_path / f"campaign{every}.json"
        spec.write_text(json.dumps(doc))
        c = campaigns.load(spec)
        counts = campaigns.run(c, tmp_path / f"out{every}", workers=1, progress=False, announce=lambda t: None)
        assert counts["ok"] == 2, counts
        rows[every] = campaigns.read_rows(tmp_path / f"out{every}").sort_values("turn_deg")
    names = [m["name"] for m in metrics]
    one, seven = rows[1][names].to_numpy(), rows[7][names].to_numpy()
    assert np.isfinite(one).all(), one
    np.testing.assert_array_equal(one, seven)


@pytest.mark.parametrize("key, value", [("hold", "5 m/s"), ("window", "16 deg"), ("hold", "2 rad")])
def test_a_metric_s_hold_or_window_is_a_time(key, value):
    from orchestrator.campaigns.metrics import MetricError, check
    spec = {"kind": "ripple", "signal": "plant.psi", "window": "16 s", key: value}
    with pytest.raises(MetricError) as err:
        check(spec, "$.metrics[0]")
    assert f"$.metrics[0].{key}" in str(err.value) and "not a unit of this quantity" in str(err.value)
    assert "s, ms, min" in str(err.value)


@pytest.mark.parametrize("key, value, expected", [("hold", "500 ms", 0.5), ("window", "2 min", 120.0),
                                                  ("hold", 3, 3.0), ("window", "16 s", 16.0)])
def test_a_metric_s_time_takes_time_units(key, value, expected):
    from orchestrator.campaigns.metrics import check, seconds
    check({"kind": "ripple", "signal": "plant.psi", "window": "16 s", key: value}, "$.metrics[0]")
    assert seconds(value, key) == expected


def test_an_examples_folder_carries_its_fmus_and_runs_moved_under_another_cache(tmp_path):
    """`examples -o DIR` names DIR/fmus relative to its files: moved elsewhere, with its FMUs
    removed and XDG_CACHE_HOME pointing at a folder that does not exist, the run builds them there."""
    import json
    import os
    import shutil
    _cli("examples", "-o", str(tmp_path / "ex"), module="auv_study")
    doc = json.loads((tmp_path / "ex" / "scenario3.json").read_text())
    assert {c["fmu"] for c in doc["components"]} == {"fmus/Reference.fmu", "fmus/SMC.fmu", "fmus/Allocator.fmu",
                                                    "fmus/Plant.fmu"}
    moved = tmp_path / "elsewhere" / "ex"
    shutil.move(str(tmp_path / "ex"), str(moved))
    for fmu in (moved / "fmus").glob("*.fmu"):
        fmu.unlink()
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "no-such-cache")}
    run = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(moved / "scenario3.json"), "--stop-time",
                          "2", "-o", str(tmp_path / "s3.csv"), "-q"], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert (moved / "fmus" / "Plant.fmu").is_file()
    assert not (tmp_path / "no-such-cache" / "auv-heading-cosim").exists()  # (the C stepper may be cached there)


def test_examples_written_again_keeps_the_files_the_user_edited(tmp_path):
    ex = tmp_path / "ex"
    _cli("examples", "-o", str(ex), module="auv_study")
    shipped = (ex / "scenario3.json").read_text()
    (ex / "scenario3.json").write_text(shipped.replace('"stop": 80.0', '"stop": 12.0'))  # the user's edit
    (ex / "scenario1.json").write_text("{}")                                               # another
    (ex / "scenario2.json").unlink()                                                       # one removed
    again = _cli("examples", "-o", str(ex), module="auv_study")
    assert again.returncode == 0
    assert '"stop": 12.0' in (ex / "scenario3.json").read_text() and (ex / "scenario1.json").read_text() == "{}"
    assert (ex / "scenario2.json").is_file()  # not edited, only missing: written again
    assert "kept 2 files changed since written (scenario1.json, scenario3.json)" in again.stderr, again.stderr
    assert "--force" in again.stderr
    forced = _cli("examples", "-o", str(ex), "--force", module="auv_study")
    assert forced.returncode == 0 and (ex / "scenario3.json").read_text() == shipped and "kept" not in forced.stderr
    # a folder that held a file of the same name before examples ever wrote there: kept too
    other = tmp_path / "other"
    other.mkdir()
    (other / "scenario3.json").write_text("mine")
    _cli("examples", "-o", str(other), module="auv_study")
    assert (other / "scenario3.json").read_text() == "mine"


def test_a_missing_fmu_at_an_absolute_path_is_not_called_relative(tmp_path):
    import json
    doc = json.loads((ROOT / "ssp" / "scenario1.json").read_text())
    doc["components"][3]["fmu"] = str(tmp_path / "gone" / "Plant.fmu")
    (tmp_path / "s.json").write_text(json.dumps(doc))
    said = _cli("validate", str(tmp_path / "s.json"))
    assert said.returncode == 2 and "FMU not found" in said.stderr + said.stdout
    assert "which is relative to the system file" not in said.stderr + said.stdout


def test_the_interop_matrix_keeps_the_tracked_page_on_a_machine_without_a_tool():
    from orchestrator.export import omsimulator
    if not omsimulator.available():
        pytest.skip("OMSimulator is installed here: the script would write the tracked page, as it should")
    tracked = ROOT / "docs" / "interop-matrix.md"
    before = tracked.read_bytes()
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "interop_matrix.py")], cwd=ROOT,
                         capture_output=True, text=True, timeout=900)
    assert tracked.read_bytes() == before
    assert "OMSimulator is not installed here" in run.stderr and "--partial" in run.stderr, run.stderr
    partial = (ROOT / "runs" / "interop-matrix.md").read_text()
    assert "not installed here" in partial and "| `Plant.fmu` |" in partial
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]


def test_a_rerun_never_writes_over_the_campaign_s_own_files(tmp_path):
    import json
    import pandas as pd
    from orchestrator import campaigns
    doc = {"name": "one", "system": str(_scenario1_with(tmp_path)), "stop_time": 2.0,
           "factors": {"turn_deg": {"values": [20.0]}}, "set": {"reference.heading_table_deg": "0 {turn_deg}"},
           "design": {"type": "grid"}, "keep_logs": "all",
           "metrics": [{"name": "psi_max", "kind": "max", "signal": "plant.psi"}]}
    (tmp_path / "c.json").write_text(json.dumps(doc))
    out = tmp_path / "out"
    assert campaigns.run(campaigns.load(tmp_path / "c.json"), out, workers=1, progress=False,
                         announce=lambda t: None)["ok"] == 1
    log = next((out / "logs").glob("*.mcap"))
    kept = {p: p.read_bytes() for p in (out / "results.parquet", out / "campaign.json", log)}
    for target in (out / "results.parquet", out / "campaign.json", log, out / "parts" / "x.parquet",
                   out / "report.md", tmp_path / "out" / ".." / "out" / "results.parquet"):
        said = _cli("campaign", "rerun", out, "0", "-o", target)
        assert said.returncode == 2, (target, said.stdout, said.stderr)
        assert "the campaign's own" in said.stderr and "give another output file" in said.stderr, said.stderr
    assert {p: p.read_bytes() for p in kept} == kept
    fine = _cli("campaign", "rerun", out, "0", "-o", out / "case0.mcap")
    assert fine.returncode == 0, fine.stderr
    psi_max = float(fine.stdout.split("psi_max = ")[1].split()[0])
    assert abs(psi_max - pd.read_parquet(out / "results.parquet")["psi_max"].iloc[0]) < 1e-5 * abs(psi_max)


def test_report_labels_carry_the_file_s_names_and_units_and_cell_text_stays_readable():
    import matplotlib
    from orchestrator.campaigns.report import _text_colour, factor_label, metric_label
    doc = {"factors": {"U": {"values": [0.2], "label": "speed U", "unit": "m/s"}, "n": {"values": [1]}},
           "metrics": [{"name": "settle_s", "kind": "settling_time", "band": "1 deg"},
                       {"name": "os", "kind": "overshoot", "label": "overshoot"},
                       {"name": "psi_deg", "kind": "final", "unit": "deg", "label": "final heading"},
                       {"name": "tv", "kind": "total_variation", "limit": "30 deg"},
                       {"name": "m", "kind": "mean", "unit": "1"}]}
    assert factor_label(doc, "U") == "speed U (m/s)" and factor_label(doc, "n") == "n"
    assert [metric_label(doc, m["name"]) for m in doc["metrics"]] == [
        "settle_s (s)", "overshoot (%)", "final heading (deg)", "tv (x 30 deg)", "m"]
    assert metric_label(doc, "first.overshoot_pct") == "first.overshoot_pct"  # another package's field
    viridis = matplotlib.colormaps["viridis"]
    assert _text_colour(viridis(1.0)) == "black" and _text_colour(viridis(0.0)) == "white"


def test_a_label_names_a_metric_in_reports_only_and_leaves_the_cases_as_they_were(tmp_path):
    import json
    from orchestrator import campaigns
    doc = json.loads((ROOT / "ssp" / "campaigns" / "speed-step.json").read_text())
    doc["system"] = str(ROOT / "ssp" / "scenario1.json")
    (tmp_path / "a.json").write_text(json.dumps(doc))
    for m in doc["metrics"]:
        m["label"] = m["label"] + " (renamed)"
    (tmp_path / "b.json").write_text(json.dumps(doc))
    a, b = campaigns.load(tmp_path / "a.json"), campaigns.load(tmp_path / "b.json")
    assert [k.key for k in a.cases] == [k.key for k in b.cases]


def test_after_a_run_one_line_says_what_to_do_next_and_each_command_in_it_works(tmp_path):
    import shlex
    log = tmp_path / "s1.mcap"
    run = _cli("run", ROOT / "ssp" / "scenario1.json", "--stop-time", "10", "-o", log)
    assert run.returncode == 0, run.stderr
    hints = [line for line in run.stderr.splitlines() if line.startswith("next: ")]
    assert len(hints) == 1, run.stderr
    steps = hints[0][len("next: "):].split("; ")
    assert steps[-1].startswith("open it in Foxglove")
    commands = [shlex.split(s) for s in steps[:-1]]
    assert [c[:4] for c in commands] == [["python", "-m", "orchestrator", "info"],
                                         ["python", "-m", "orchestrator", "convert"],
                                         ["python", "-m", "auv_study", "plot"], ["python", "-m", "auv_study", "metrics"]]
    for c in commands:
        done = subprocess.run([sys.executable, *c[1:]], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, (c, done.stderr)
    assert (tmp_path / "s1.csv").is_file() and any((tmp_path / "s1_figures").glob("*.png"))
    # a run with -q says nothing more; a system that is not the heading loop gets the master's tools only
    assert "next:" not in _cli("run", ROOT / "ssp" / "scenario1.json", "--stop-time", "1", "-o", log, "-q").stderr
    alone = _cli("run", fmu_path("Plant"), "--stop-time", "1", "-o", tmp_path / "p.mcap")
    assert "next: " in alone.stderr and "auv_study" not in alone.stderr, alone.stderr
