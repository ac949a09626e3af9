"""Faults lose nothing: an FMU error, an exception, SIGINT, SIGTERM and SIGKILL all leave a log."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader

from fmu_harness import FMU_DIR, ROOT
from orchestrator.cli import main
from orchestrator.records.logs import info, read_channels

SCENARIO3 = ROOT / "ssp" / "scenario3.json"


def system_with(tmp_path, **changes):
    doc = json.loads(SCENARIO3.read_text())
    for comp in doc["components"]:
        comp["fmu"] = str(FMU_DIR / comp["fmu"].split("/")[-1])
    doc.update(changes)
    path = tmp_path / "system.json"
    path.write_text(json.dumps(doc))
    return path


def log_messages(path):
    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f, validate_crcs=True).iter_messages(topics=["/log"])]


def test_an_fmu_failing_at_5_s_leaves_a_readable_log_up_to_5_s(tmp_path, capsys):
    # A sensor fault: from 5 s the rudder command is NaN, which Plant.fmu refuses (fmi2Error).
    path = system_with(tmp_path, events=[{"set": "plant.delta_cmd", "at": 5.0, "value": "nan"}])
    out = tmp_path / "fault.mcap"
    code = main(["run", str(path), "-o", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 1
    assert "failed: plant: fmi2DoStep returned error at t = 5 s" in err
    p = read_channels(out)["/plant"]
    assert p["t"][-1] == pytest.approx(5.0) and len(p["t"]) == 501
    assert all(np.isfinite(p["psi"]))
    logs = log_messages(out)
    fault = [m for m in logs if m["name"] == "plant" and m["level"] == 4]
    assert any("input 'delta_cmd' = nan at t = 5 s" in m["message"] for m in fault)
    assert any("fmi2DoStep returned error at t = 5 s" in m["message"] for m in fault)
    assert fault[-1]["timestamp"] == {"sec": 5, "nsec": 0}


def test_an_exception_in_the_master_leaves_a_readable_log(tmp_path, capsys, monkeypatch):
    from orchestrator.master import algorithm, stepper

    def failing_in(cls):
        original = cls.step

        def failing(self, t, h):
            if t >= 2.0 - 1e-9:
                raise RuntimeError("injected failure")
            original(self, t, h)
        monkeypatch.setattr(cls, "step", failing)
    failing_in(algorithm.GaussSeidel)  # the Python loop
    failing_in(stepper.NativeSteps)    # the C loop, where it is built
    out = tmp_path / "exc.mcap"
    code = main(["run", str(SCENARIO3), "-o", str(out), "-q"])
    assert code == 1
    assert "RuntimeError: injected failure" in capsys.readouterr().err
    p = read_channels(out)["/plant"]
    assert p["t"][-1] == pytest.approx(2.0)
    assert any("injected failure" in m["message"] for m in log_messages(out))


def start_long_run(tmp_path, name):
    out = tmp_path / f"{name}.mcap"
    # A session of its own: the master and its log writer form one process group.
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(SCENARIO3), "-o", str(out),
                             "--stop-time", "100000", "-q"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    # Wait until the run has flushed a few chunks (one per second of wall time).
    partial = out.with_name(f"{out.name}.{proc.pid}.partial")  # the log while it is written
    while time.monotonic() < deadline:
        if partial.exists() and partial.stat().st_size > 150_000:
            break
        if proc.poll() is not None:
            pytest.fail(f"run ended early: {proc.communicate()}")
        time.sleep(0.1)
    else:
        proc.kill()
        pytest.fail("run did not start writing within 120 s")
    return proc, out


@pytest.mark.parametrize("sig, exit_code", [(signal.SIGINT, 130), (signal.SIGTERM, 1)])
def test_a_signal_stops_the_run_and_the_log_is_finished(tmp_path, sig, exit_code):
    proc, out = start_long_run(tmp_path, sig.name)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == exit_code, stderr
    assert f"failed: {sig.name} received" in stderr
    assert "Traceback" not in stderr
    summary = info(out)  # a finished file: footer, summary, CRCs
    assert summary["channels"]["/plant"] > 100
    assert any(sig.name in m["message"] for m in log_messages(out))


def test_a_power_cut_leaves_a_file_that_recover_rebuilds_from_its_complete_chunks(tmp_path):
    proc, out = start_long_run(tmp_path, "killed")
    time.sleep(1.5)
    os.killpg(proc.pid, signal.SIGKILL)  # the master and the writer at once, as a power cut would
    proc.communicate(timeout=60)
    assert not out.exists()  # the log is moved into place only when finished
    out = out.with_name(f"{out.name}.{proc.pid}.partial")
    with pytest.raises(Exception):
        info(out)  # no footer: not readable as a finished file
    fixed = tmp_path / "fixed.mcap"
    assert main(["recover", str(out), "-o", str(fixed)]) == 0
    data = read_channels(fixed)
    plant = data["/plant"]
    assert len(plant["t"]) > 100
    assert np.allclose(np.diff(plant["t"]), 0.01)  # contiguous: nothing in the middle is lost
    assert abs(len(data["/controller"]["t"]) - len(plant["t"])) <= 1  # a chunk may end mid-step
    assert info(fixed)["metadata"]["run"]["algorithm"] == "gauss-seidel"


def test_a_killed_master_still_gets_its_log_finished_by_the_writer(tmp_path):
    proc, out = start_long_run(tmp_path, "master_killed")
    os.kill(proc.pid, signal.SIGKILL)  # the master only: the writer sees its input end
    proc.communicate(timeout=60)
    out = out.with_name(f"{out.name}.{proc.pid}.partial")  # finished, left under its private name
    deadline = time.monotonic() + 60
    while True:
        try:
            summary = info(out)
            break
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    assert summary["channels"]["/plant"] > 100
    plant = read_channels(out, ["/plant"])["/plant"]
    assert np.allclose(np.diff(plant["t"]), 0.01)
