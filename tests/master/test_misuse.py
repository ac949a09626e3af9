"""Misuse from outside, beyond the first round of hardening (docs/reliability.md): campaign files,
folders and command lines, the Python API, and what the first round left. Each is one line naming
the file, the field or the argument and what would be valid; exit 2 or InvalidSystem; no traceback,
nothing of the user's clobbered, nothing left behind."""
from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from fmu_harness import ROOT
from orchestrator import campaigns
from orchestrator.campaigns import expressions
from orchestrator.cli import main

SYSTEM = ROOT / "ssp" / "scenario1.json"


def campaign_doc(**changes) -> dict:
    doc = {"name": "small", "system": str(SYSTEM), "stop_time": 1.0,
           "factors": {"U": {"values": [0.3, 0.6]}}, "set": {"plant.U0": "U"},
           "design": {"type": "grid"},
           "metrics": [{"name": "psi_final", "kind": "final", "signal": "plant.psi"}], "keep_logs": "none"}
    doc.update(changes)
    return doc


def write(folder, doc, name="study.json"):
    path = folder / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def refused(capsys, *argv) -> str:
    code = main(list(map(str, argv)))
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and err.strip(), err
    return err


@pytest.mark.parametrize("text, words", [
    ("-" * 999 + "U", "levels deep: at most 50"),
    ("(floor(10)**floor(9999))**floor(9999)", "overflows"),
    ("floor(10)**400", "overflows"),
    ("exp(1000)", "overflows"),
])
def test_the_evaluator_refuses_by_the_size_of_the_result_at_once(text, words):
    started = time.monotonic()
    with pytest.raises(expressions.ExpressionError, match=words):
        expressions.evaluate(text, {"U": 1.0})
    assert time.monotonic() - started < 1.0


@pytest.mark.parametrize("changes, words", [
    ({"design": {"type": "lhs", "samples": 4.5, "seed": 1}}, r"\$.design.samples: 4.5: valid is a whole number"),
    ({"timeout_s": float("nan")}, r"\$.timeout_s: NaN or Infinity"),
    ({"timeout_s": float("inf")}, r"\$.timeout_s: NaN or Infinity"),
    ({"factors": {"case": {"values": [1, 2]}}, "set": {"plant.U0": "0.3 + 0 * case"}}, r"'case' is a column of every"),
    ({"factors": {"index": {"values": [1, 2]}}, "set": {"plant.U0": "0.3 + 0 * index"}}, r"'index' is a column"),
    ({"metrics": [{"name": "status", "kind": "final", "signal": "plant.psi"}]}, r"'status' is already a column"),
    ({"metrics": [{"name": "U", "kind": "final", "signal": "plant.psi"}]}, r"'U' is already a column"),
    ({"factors": {"x": {"low": 0, "high": 1}}, "set": {"plant.U0": "0.3 + 0 * x"},
      "design": {"type": "saltelli", "samples": 4194304, "seed": 1}}, r"makes 12582912 cases; at most 100000"),
])
def test_bad_fields_are_refused_with_their_path(tmp_path, capsys, changes, words):
    import re
    err = refused(capsys, "campaign", "validate", write(tmp_path, campaign_doc(**changes)))
    assert re.search(words, err), err


def test_whole_numbers_written_with_a_decimal_point_are_taken(tmp_path):
    doc = campaign_doc(factors={"U": {"low": 0.3, "high": 0.6}}, design={"type": "lhs", "samples": 4.0, "seed": 1.0})
    assert len(campaigns.load(write(tmp_path, doc), check_cases=False).cases) == 4


def test_a_key_given_twice_deep_files_and_files_that_are_not_files(tmp_path, capsys):
    text = json.dumps(campaign_doc()).replace('"factors": {', '"factors": {"U": {"values": [9]}, ', 1)
    assert refused(capsys, "campaign", "validate", write(tmp_path, text)).count("'U' is given twice")
    deep = write(tmp_path, "[" * 100000 + "]" * 100000, "deep.json")
    assert "nested too deep" in refused(capsys, "campaign", "validate", deep)
    assert "not a regular file" in refused(capsys, "campaign", "validate", "/dev/zero")
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    assert "not a regular file" in refused(capsys, "campaign", "validate", fifo)
    # the system loader refuses a duplicated key the same way
    sys_text = SYSTEM.read_text().replace('"name": "scenario1",', '"name": "scenario1", "name": "twice",', 1)
    (tmp_path / "fmus").mkdir()
    assert "'name' is given twice" in refused(capsys, "validate", write(tmp_path, sys_text, "system.json"))


def test_a_factor_no_set_uses_still_makes_distinct_cases_and_resume_runs_none_again(tmp_path):
    doc = campaign_doc(factors={"U": {"values": [0.3, 0.6]}, "replica": {"values": [1, 2]}})
    c = campaigns.load(write(tmp_path, doc))
    assert len({k.key for k in c.cases}) == 4
    out = tmp_path / "out"
    said = []
    assert campaigns.run(c, out, workers=1, progress=False, announce=said.append)["ran"] == 4
    assert len(campaigns.read_rows(out)) == 4
    # off a terminal the campaign says where it is: a line at every tenth of its cases
    assert any(line.startswith("small: 4 of 4 cases (0 not ok)") for line in said), said
    assert campaigns.run(c, out, workers=1, resume=True, progress=False, announce=lambda t: None)["ran"] == 0


def test_the_campaign_file_is_never_overwritten_by_the_runs_record(tmp_path, capsys):
    path = write(tmp_path, campaign_doc(), "campaign.json")
    before = path.read_text()
    for extra in ([], ["--resume"]):
        err = refused(capsys, "campaign", "run", path, "-o", tmp_path, *extra)
        assert "is the campaign file itself" in err
    assert path.read_text() == before


def test_output_folders_that_cannot_be_ours(tmp_path, capsys):
    path = write(tmp_path, campaign_doc())
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    pd.DataFrame({"x": [1]}).to_parquet(foreign / "results.parquet")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    (tmp_path / "a_file").write_text("x")
    logs_file = tmp_path / "logs_is_a_file"
    logs_file.mkdir()
    (logs_file / "logs").write_text("x")
    for out, words in [(foreign, "but no campaign.json"), (tmp_path / "dangling", "symbolic link to nothing"),
                       (tmp_path / "a_file" / "below", "cannot be the results folder"),
                       (tmp_path / ("x" * 300), "cannot be the results folder"),
                       ("/proc/campaign", "cannot be the results folder"),
                       (logs_file, "logs is a file")]:
        assert words in refused(capsys, "campaign", "run", path, "-o", out), out
    assert (foreign / "results.parquet").is_file() and not (tmp_path / "nowhere").exists()


def test_corrupt_results_and_records_are_named_not_tracebacks(tmp_path, capsys):
    path = write(tmp_path, campaign_doc())
    out = tmp_path / "out"
    campaigns.run(campaigns.load(path), out, workers=1, progress=False, announce=lambda t: None)
    results = out / "results.parquet"
    good = results.read_bytes()
    results.write_bytes(good[: len(good) // 2])
    for argv in (["campaign", "run", path, "-o", out, "--resume"], ["campaign", "status", out],
                 ["campaign", "report", out], ["campaign", "rerun", out, "0", "-o", tmp_path / "c.mcap"]):
        assert "results.parquet: cannot read the rows" in refused(capsys, *argv), argv
    results.write_bytes(good)
    (out / "campaign.json").write_text("{not json")
    for argv in (["campaign", "status", out], ["campaign", "run", path, "-o", out, "--resume"]):
        assert "campaign.json: cannot read the campaign record" in refused(capsys, *argv), argv


def test_one_campaign_run_per_folder_at_a_time(tmp_path, capsys):
    path = write(tmp_path, campaign_doc(stop_time=20.0, factors={"U": {"values": [0.3, 0.4, 0.5, 0.6]}}))
    out = tmp_path / "out"
    c = campaigns.load(path)
    first = threading.Thread(target=campaigns.run, args=(c, out),
                             kwargs={"workers": 1, "progress": False, "announce": lambda t: None})
    first.start()
    deadline = time.monotonic() + 60
    while not (out / ".campaign.lock").exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    with pytest.raises(campaigns.CampaignError, match="another campaign run is writing"):
        campaigns.run(c, out, workers=1, resume=True, progress=False, announce=lambda t: None)
    first.join(timeout=120)
    assert len(campaigns.read_rows(out)) == 4 and not (out / ".campaign.lock").exists()


def test_a_full_disk_ends_the_campaign_with_one_line_and_the_rows_before_it(tmp_path, monkeypatch):
    from orchestrator.campaigns import store
    path = write(tmp_path, campaign_doc(factors={"U": {"values": [0.3, 0.4, 0.5, 0.6]}}))
    out = tmp_path / "out"
    monkeypatch.setattr(store, "FLUSH_ROWS", 1)
    real, calls = pd.DataFrame.to_parquet, []

    def full_after_two(self, where, *a, **k):
        calls.append(where)
        if len(calls) > 2 and str(where).endswith(".tmp") and "parts" in str(where):
            raise OSError(28, "No space left on device")
        return real(self, where, *a, **k)
    monkeypatch.setattr(pd.DataFrame, "to_parquet", full_after_two)
    with pytest.raises(campaigns.CampaignError, match="No space left on device.*--resume"):
        campaigns.run(campaigns.load(path), out, workers=1, progress=False, announce=lambda t: None)
    monkeypatch.setattr(pd.DataFrame, "to_parquet", real)
    assert not list((out / "parts").glob("*.tmp"))
    kept = campaigns.read_rows(out)
    assert len(kept) == 2 and (kept["status"] == "ok").all()
    assert campaigns.run(campaigns.load(path), out, workers=1, resume=True, progress=False,
                         announce=lambda t: None)["ran"] == 2


def test_workers_and_schedulers_that_are_none(tmp_path, capsys):
    path = write(tmp_path, campaign_doc())
    with pytest.raises(SystemExit) as stop:  # argparse's own refusal: exit 2, one usage line
        main(["campaign", "run", str(path), "-o", str(tmp_path / "o"), "--workers", "-1"])
    assert stop.value.code == 2 and "valid is a whole number >= 1" in capsys.readouterr().err
    for address in ("tcp://127.0.0.1:9", "not an address"):
        err = refused(capsys, "campaign", "run", path, "-o", tmp_path / "o2", "--scheduler", address)
        assert "cannot reach a Dask scheduler" in err, err
    with pytest.raises(campaigns.CampaignError, match="workers = 0"):
        campaigns.run(campaigns.load(path), tmp_path / "o3", workers=0)


# --- the Python API ---------------------------------------------------------------------------------
import orchestrator  # noqa: E402

SCENARIO = ROOT / "ssp" / "scenario1.json"


@pytest.mark.parametrize("kwargs, words", [
    ({"parameters": ["controller.lambda", 2.0]}, "parameters: list given: valid is a mapping"),
    ({"algorithm": "newton"}, "algorithm: 'newton': valid are 'gauss-seidel', 'jacobi'"),
    ({"record": "plant.psi"}, r"record: 'plant.psi': valid are 'all', None or a list"),
    ({"record": ["plant.nope"]}, "record: 'plant.nope': not a variable of the system"),
    ({"record": ["plant.I_z"]}, "record: 'plant.I_z': a parameter Real"),
    ({"observers": [object()]}, r"observers\[0\]: object given"),
    ({"manipulators": [3]}, r"manipulators\[0\]: int given"),
])
def test_api_misuse_is_invalid_system_naming_the_argument(kwargs, words):
    import re
    with pytest.raises(orchestrator.InvalidSystem) as err:
        orchestrator.simulate(SCENARIO, stop_time=0.1, **kwargs)
    assert re.search(words, str(err.value)), str(err.value)


class Setter(orchestrator.Manipulator):
    def __init__(self, target):
        self.target = target

    def exposed(self):
        return [self.target]

    def step_commencing(self, t, inputs, log):
        inputs.set(self.target, 0.1)


@pytest.mark.parametrize("target, words", [("plant.nope", "not a variable of the system"),
                                           ("controller.tau_c", "an output Real; a manipulator sets Real inputs")])
def test_a_manipulator_on_what_is_not_an_input_is_refused(target, words):
    with pytest.raises(orchestrator.InvalidSystem, match=words):
        orchestrator.simulate(SCENARIO, stop_time=0.1, manipulators=[Setter(target)])


def test_a_manipulator_may_name_its_input_as_text_or_endpoint():
    for target in ("plant.delta_cmd", orchestrator.Endpoint("plant", "delta_cmd")):
        r = orchestrator.simulate(SCENARIO, stop_time=0.2, manipulators=[Setter(target)], record=["plant.delta_cmd"])
        assert r.completed and r["plant.delta_cmd"][-1] == 0.1


class Raising(orchestrator.Observer):
    def __init__(self, hook):
        self.hook = hook

    def __getattribute__(self, name):
        if name in ("started", "initialized", "stepped", "logged", "finished") and name == object.__getattribute__(self, "hook"):
            def boom(*args):
                raise ValueError(f"boom in {name}")
            return boom
        return object.__getattribute__(self, name)


@pytest.mark.parametrize("hook", ["started", "initialized", "stepped", "finished"])
def test_an_observer_that_raises_ends_the_run_with_its_own_name_and_words(hook):
    r = orchestrator.simulate(SCENARIO, stop_time=0.2, observers=[Raising(hook)])
    assert not r.completed and f"boom in {hook}" in r.reason, r.reason
    assert "_order" not in r.reason
    if hook != "stepped":
        assert f"Raising.{hook} raised ValueError" in r.reason


# --- what the first round left --------------------------------------------------------------------
def fmu_with(tmp_path, name: str, edit) -> "Path":
    """Plant.fmu rewritten entry by entry: ``edit(name, data)`` -> [(name, data), ...]."""
    import zipfile
    from fmu_harness import FMU_DIR
    out = tmp_path / name
    with zipfile.ZipFile(FMU_DIR / "Plant.fmu") as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            for n, data in edit(info.filename, src.read(info)):
                dst.writestr(n, data)
    return out


def system_with_plant(tmp_path, plant_fmu) -> "Path":
    from fmu_harness import FMU_DIR
    doc = json.loads(SCENARIO.read_text())
    for c in doc["components"]:
        c["fmu"] = str(plant_fmu if c["name"] == "plant" else FMU_DIR / os.path.basename(c["fmu"]))
    doc.pop("output", None)
    path = tmp_path / "system.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("edit, words", [
    (lambda n, d: [(n, d), ("../outside.txt", b"x")] if n == "modelDescription.xml" else [(n, d)],
     "points outside the archive's folder"),
    (lambda n, d: [(n, d.replace(b'modelIdentifier="Plant"', b'modelIdentifier="Other"'))],
     "no binaries/linux64/Other.so"),
    (lambda n, d: [(n, d)] if n == "modelDescription.xml" else [], "no binaries/linux64/Plant.so"),
    (lambda n, d: [(n, d), ("resources/zeros.bin", b"\0" * (8 * 2**20))] if n == "modelDescription.xml" else [(n, d)],
     "compressed"),
])
def test_validate_refuses_the_fmus_that_run_refuses_and_names_the_component(tmp_path, capsys, edit, words):
    path = system_with_plant(tmp_path, fmu_with(tmp_path, "Plant.fmu", edit))
    err = refused(capsys, "validate", path)
    assert words in err and "component 'plant'" in err, err
    assert "component 'plant'" in refused(capsys, "run", path, "--no-build", "-o", tmp_path / "x.mcap")


def test_steps_paths_and_folders_that_cannot_run(tmp_path, capsys):
    assert "far beyond the step budget" in refused(capsys, "run", SCENARIO, "--step", "1e-308")
    long = tmp_path / ("a" * 5000 + ".json")
    err = refused(capsys, "run", long)
    assert "File name too long" in err and len(err) < 600
    assert "cannot read the file" in refused(capsys, "run", str(tmp_path / "a\x01b.json"))
    assert "cannot write the log there" in refused(capsys, "run", SCENARIO, "-o", "/proc/x.mcap")


def test_a_run_leaves_only_its_log(tmp_path):
    assert main(["run", str(SCENARIO), "--stop-time", "0.5", "-q", "-o", str(tmp_path / "r.mcap")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.mcap"]


def test_an_ssd_with_an_algorithm_that_is_none_is_refused_by_validate(tmp_path, capsys):
    import zipfile
    assert main(["export-ssp", str(SCENARIO), "-o", str(tmp_path / "good.ssp")]) == 0
    with zipfile.ZipFile(tmp_path / "good.ssp") as z:
        entries = {n: z.read(n) for n in z.namelist()}
    text = entries["SystemStructure.ssd"].decode()
    assert 'algorithm="gauss-seidel"' in text
    entries["SystemStructure.ssd"] = text.replace('algorithm="gauss-seidel"', 'algorithm="bogus"').encode()
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as z:
        for n, d in entries.items():
            z.writestr(n, d)
    assert "algorithm 'bogus': valid are 'gauss-seidel', 'jacobi'" in refused(capsys, "validate", bad)


def test_both_entry_points_say_their_versions_and_every_argument_has_help(capsys):
    import argparse
    import fmpy
    from auv_study.__main__ import main as study_main
    from auv_study.__main__ import parser as study_parser
    from orchestrator.cli import parser as master_parser
    for entry, word in ((main, "orchestrator"), (study_main, "auv_study")):
        with pytest.raises(SystemExit) as done:
            entry(["--version"])
        line = capsys.readouterr().out.strip()
        assert done.value.code == 0 and "\n" not in line
        assert line.startswith(f"{word} {orchestrator.__version__}") and f"fmpy {fmpy.__version__}" in line
        assert "pythonfmu" in line and "piqp" in line and "Python 3." in line

    def silent(p, path):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sub in a.choices.items():
                    yield from silent(sub, path + [name])
            elif not a.help:
                yield " ".join(path + [a.dest])
    assert not list(silent(master_parser(), ["orchestrator"])) + list(silent(study_parser(), ["auv_study"]))
