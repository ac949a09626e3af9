"""Inputs and outputs that cannot hurt: refused outputs, the private log file and its lock, safe
default names, numbers checked where they are parsed, bounded archives, a log even when an FMU
cannot be instantiated. Each case is a class of input, not one example."""
from __future__ import annotations

import json
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from fmu_harness import FMU_DIR, ROOT
from orchestrator.cli import main
from orchestrator.records.logs import info, read_channels

SCENARIO = ROOT / "ssp" / "scenario1.json"


def system_file(tmp_path: Path, **changes) -> Path:
    doc = json.loads(SCENARIO.read_text())
    for c in doc["components"]:
        c["fmu"] = str(FMU_DIR / Path(c["fmu"]).name)
    doc["experiment"]["stop"] = 1.0
    doc.pop("output", None)  # the log goes where the test says, or to runs/<name>.mcap
    for key, value in changes.items():
        section, _, field = key.partition("__")
        if field:
            doc.setdefault(section, {})[field] = value
        else:
            doc[section] = value
    path = tmp_path / "system.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("target", ["system", "fmu", "folder", "foreign", "symlink-to-input"])
def test_an_output_that_would_destroy_something_is_refused_and_left_intact(tmp_path, capsys, target):
    system = system_file(tmp_path)
    foreign = tmp_path / "notes.txt"
    foreign.write_text("keep me")
    link = tmp_path / "link.mcap"
    link.symlink_to(system)
    out = {"system": system, "fmu": FMU_DIR / "Plant.fmu", "folder": tmp_path, "foreign": foreign,
           "symlink-to-input": link}[target]
    before = out.read_bytes() if out.is_file() else None
    assert main(["run", str(system), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "output:" in err and "Traceback" not in err
    if before is not None:
        assert out.read_bytes() == before


def test_a_log_of_ours_is_replaced_and_the_replacement_announced(tmp_path, capsys):
    system, out = system_file(tmp_path), tmp_path / "run.mcap"
    assert main(["run", str(system), "-o", str(out)]) == 0
    assert main(["run", str(system), "-o", str(out), "--stop-time", "0.5"]) == 0
    assert "replacing the log" in capsys.readouterr().err
    assert info(out)["end_s"] == pytest.approx(0.5)
    assert not list(tmp_path.glob("*.partial"))


def test_a_second_run_to_the_same_log_is_refused_while_the_first_writes_it(tmp_path):
    # long enough (60,000 steps) that the first still writes when the second starts
    system, out = system_file(tmp_path, experiment__stop=600.0), tmp_path / "run.mcap"
    first = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(system), "-o", str(out), "-q"],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob("run.mcap.*.partial")) and time.monotonic() < deadline:
        time.sleep(0.02)
    second = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(system), "-o", str(out), "-q"],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    first.communicate(timeout=120)
    assert first.returncode == 0
    assert second.returncode == 2 and "another run is writing this log" in second.stderr
    assert info(out)["end_s"] == pytest.approx(600.0)  # the first run's log, whole


def test_the_default_log_name_is_reduced_to_a_safe_file_name_in_runs(tmp_path):
    system = system_file(tmp_path, name="../../escape me")
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(system), "-q"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "runs" / "escape_me.mcap").is_file()
    assert not (tmp_path.parent.parent / "escape me.mcap").exists()


@pytest.mark.parametrize("args, field", [
    # NaN and infinity are refused by the option itself, naming it (the file's own value by its field)
    (["--stop-time", "nan"], "argument --stop-time: nan: valid is a finite number"),
    (["--stop-time", "inf"], "argument --stop-time: inf: valid is a finite number"),
    (["--stop-time", "1e400"], "argument --stop-time: 1e400: valid is a finite number"),
    (["--stop-time", "1e-300"], "zero steps"),
    (["--step", "1e308"], "zero steps"), (["--stop-time", "1e6", "--step", "1e-4"], "step budget"),
    (["--set", "plant.A_d=NaN"], "plant.A_d"), (["--set", "plant.A_d=1e400"], "plant.A_d"),
    (["--set", "plant.A_d=" + "9" * 400], "plant.A_d"), (["--set", "controller.phi=0"], "controller.phi"),
    (["--set", "plant.N_ur=1"], "valid is <= 0"), (["--set", "reference.speed_table=0 \u0000"], "NUL"),
])
def test_numbers_and_values_that_cannot_run_are_refused_with_exit_2(tmp_path, capsys, args, field):
    try:
        code = main(["run", str(system_file(tmp_path)), "-o", str(tmp_path / "x.mcap"), "-q", *args])
    except SystemExit as refused:  # argparse refuses an option's value itself, exit 2
        code = refused.code
    assert code == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err, err
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize("changes, field", [
    ({"experiment__start": -1.0}, "$.experiment.start"),
    ({"events": [{"set": "plant.delta_cmd", "at": 5.0, "value": 0.1}]}, "$.events[0].at"),
    ({"output__signals": ["plant.T_U"]}, "$.output.signals[0]"),
])
def test_validate_refuses_what_run_would_fail_on(tmp_path, capsys, changes, field):
    assert main(["validate", str(system_file(tmp_path, **changes))]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err, err


def test_a_component_named_like_the_log_channel_is_refused(tmp_path, capsys):
    doc = json.loads(system_file(tmp_path).read_text())
    doc["components"][0]["name"] = "log"
    doc["connections"] = [{"from": c["from"].replace("reference.", "log."), "to": c["to"]} for c in doc["connections"]]
    (tmp_path / "s.json").write_text(json.dumps(doc))
    assert main(["validate", str(tmp_path / "s.json")]) == 2
    assert "'log' is reserved" in capsys.readouterr().err


def test_json_nested_too_deep_and_paths_that_cannot_exist_are_clear_errors(tmp_path, capsys):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000 + "]" * 100000)
    assert main(["validate", str(deep)]) == 2
    assert main(["validate", "x" * 5000 + ".json"]) == 2
    assert main(["validate", "a\x00b.json"]) == 2
    assert "Traceback" not in capsys.readouterr().err


def ssp_with(tmp_path, entries: dict, name="bad.ssp") -> Path:
    path = tmp_path / name
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for arcname, data in entries.items():
            if isinstance(data, zipfile.ZipInfo):
                z.writestr(data, b"target")
            else:
                z.writestr(arcname, data)
    return path


def test_archives_are_unpacked_within_limits_and_refused_otherwise(tmp_path, capsys, monkeypatch):
    bomb = ssp_with(tmp_path, {"SystemStructure.ssd": b"<x/>", "resources/zeros.bin": b"\0" * (8 * 2**20)})
    assert main(["validate", str(bomb)]) == 2
    assert "compressed" in capsys.readouterr().err  # 8 MB of zeros compress far beyond 200:1
    monkeypatch.setenv("ORCHESTRATOR_MAX_RATIO", "1e9")
    monkeypatch.setenv("ORCHESTRATOR_MAX_UNPACKED_MB", "4")
    assert main(["validate", str(bomb)]) == 2
    assert "ORCHESTRATOR_MAX_UNPACKED_MB" in capsys.readouterr().err
    link = zipfile.ZipInfo("resources/a")
    link.external_attr = (0o120777 << 16)
    sym = ssp_with(tmp_path, {"SystemStructure.ssd": b"<x/>", "resources/a": link, "resources/a/b": b"x"}, "sym.ssp")
    assert main(["validate", str(sym)]) == 2
    assert "symbolic link" in capsys.readouterr().err


@pytest.mark.parametrize("ssd, why", [
    ("<?xml version='1.0' encoding='latin-1'?><x>\xe9</x>".encode("latin-1"), "not UTF-8"),
    (None, "is not a number"),
    ("noname", "needs a name"),
])
def test_broken_ssd_contents_are_clear_errors(tmp_path, capsys, ssd, why):
    assert main(["export-ssp", str(SCENARIO), "-o", str(tmp_path / "good.ssp")]) == 0
    with zipfile.ZipFile(tmp_path / "good.ssp") as z:
        text = z.read("SystemStructure.ssd").decode()
        entries = {n: z.read(n) for n in z.namelist() if n != "SystemStructure.ssd"}
    if ssd is None:
        ssd = text.replace('baseStepSize="0.01"', 'baseStepSize="abc"').encode()
    elif ssd == "noname":
        ssd = text.replace('name="plant"', "", 1).encode()
    path = ssp_with(tmp_path, {"SystemStructure.ssd": ssd, **entries})
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert why in err and "Traceback" not in err, err


def test_an_fmu_that_cannot_be_instantiated_still_leaves_a_finished_log(tmp_path, capsys):
    broken = tmp_path / "Plant.fmu"
    with zipfile.ZipFile(FMU_DIR / "Plant.fmu") as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = b"not a library" if item.filename.endswith("fmi2_python.so") else src.read(item)
            dst.writestr(item, data)
    doc = json.loads(system_file(tmp_path).read_text())
    next(c for c in doc["components"] if c["name"] == "plant")["fmu"] = str(broken)
    (tmp_path / "s.json").write_text(json.dumps(doc))
    out = tmp_path / "run.mcap"
    assert main(["run", str(tmp_path / "s.json"), "-o", str(out), "-q", "--no-build"]) == 1
    assert "fmi2Instantiate failed" in capsys.readouterr().err
    logs = read_channels(out, ["/log"]).get("/log", {})
    assert any("fmi2_python.so" in m for m in logs.get("message", []))


def test_info_into_a_closed_pipe_prints_no_traceback(tmp_path):
    out = tmp_path / "run.mcap"
    assert main(["run", str(system_file(tmp_path)), "-o", str(out), "-q"]) == 0
    r = subprocess.run(f"{sys.executable} -m orchestrator info {out} | head -n 1", shell=True, cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr


def test_a_diverging_fmu_is_the_one_blamed_and_no_non_finite_value_reaches_the_log(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    assert main(["run", str(system_file(tmp_path)), "-o", str(out), "-q",
                 "--set", "plant.I_z=1e-12", "--set", "plant.N_rdot=0"]) == 1
    err = capsys.readouterr().err
    assert "failed: plant: fmi2DoStep returned error" in err and "diverged" in err
    plant = read_channels(out, ["/plant"])["/plant"]
    assert all(v is not None for v in plant["psi"]) and all(v is not None for v in plant["r"])


def test_unsolved_qps_are_a_warning_in_the_log_and_the_summary_not_silence(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    assert main(["run", str(system_file(tmp_path)), "-o", str(out), "-q", "--set", "controller.gain_schedule=constant",
                 "--set", "controller.K=1e12"]) == 0
    said = capsys.readouterr().out
    assert "warnings in /log: allocator" in said
    assert "last warning of allocator: allocator: the QP was not solved in" in said  # the count, in the summary
    messages = read_channels(out, ["/log"])["/log"]["message"]
    assert sum("the QP was not solved at t" in m for m in messages) == 1      # the first, once
    assert any("the QP was not solved in" in m and "steps" in m for m in messages)  # and the count


def test_other_commands_refuse_outputs_that_would_destroy_something(tmp_path, capsys):
    system = system_file(tmp_path)
    assert main(["recover", str(system), "-o", str(system)]) == 2
    assert main(["export-ssp", str(system), "-o", str(system)]) == 2
    assert main(["export-ssp", str(system), "-o", str(FMU_DIR / "Plant.fmu")]) == 2
    assert main(["export-ssp", str(system), "-o", "/dev/full"]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 4 and "Traceback" not in err
    assert json.loads(system.read_text())  # untouched


def test_a_missing_fmu_outside_the_project_is_not_built_there(tmp_path, capsys):
    doc = json.loads(system_file(tmp_path).read_text())
    elsewhere = tmp_path / "elsewhere" / "Plant.fmu"
    next(c for c in doc["components"] if c["name"] == "plant")["fmu"] = str(elsewhere)
    (tmp_path / "s.json").write_text(json.dumps(doc))
    assert main(["run", str(tmp_path / "s.json"), "-q"]) == 2
    assert "not into" in capsys.readouterr().err
    assert not elsewhere.parent.exists()


def test_a_write_error_of_the_log_writer_ends_the_run_with_one_line_and_a_recoverable_log(tmp_path):
    """A file-size limit makes the writer's writes fail as a full disk would (EFBIG; Python
    ignores SIGXFSZ), after about 1 MB of log."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20))

    out = tmp_path / "run.mcap"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(ROOT / "ssp" / "scenario3.json"), "-o",
                        str(out), "-q", "--no-build"], cwd=ROOT, capture_output=True, text=True, timeout=300,
                       preexec_fn=limit)
    assert r.returncode == 1, r.stderr
    failed = [line for line in r.stderr.splitlines() if line.startswith("failed:")]
    assert len(failed) == 1 and "File too large" in failed[0] and "Traceback" not in r.stderr, r.stderr
    partial = next(tmp_path.glob("run.mcap.*.partial"))
    assert main(["recover", str(partial), "-o", str(tmp_path / "fixed.mcap")]) == 0
    assert len(read_channels(tmp_path / "fixed.mcap", ["/plant"])["/plant"]["t"]) > 100


def test_validate_refuses_an_output_the_run_could_not_write(tmp_path, capsys):
    assert main(["validate", str(system_file(tmp_path, output__mcap=str(tmp_path)))]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_reproduce_and_plot_refuse_an_output_that_is_not_a_folder(tmp_path, capsys):
    from auv_study.__main__ import main as study
    notes = tmp_path / "notes.txt"
    notes.write_text("keep me")
    assert study(["reproduce", "-o", str(notes)]) == 2
    assert study(["plot", str(notes), "-o", str(notes)]) == 2
    assert notes.read_text() == "keep me" and "not a folder" in capsys.readouterr().err
