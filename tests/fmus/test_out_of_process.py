"""FMUs run out of process (components/fmukit/native/fmi2_remote.c, fmu_server.c): in Python hosts of
another minor version (fmpy in fresh venvs of Python 3.10, 3.12 and 3.13, as pyenv has them here)
and wherever FMU_OUT_OF_PROCESS=1 asks for it. The model's results must equal the in-process run of
this interpreter bit for bit; a model process that is killed or hangs must be an fmi2Error with
its cause within a bounded time, with the log of the run kept and no process left behind."""
from __future__ import annotations

import glob
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fmu_harness import ROOT, fmu_path
from orchestrator.records.logs import info, read_channels
from test_c_host import CASES, host_args, real_outputs

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the native layer is linux64")
SCENARIO3 = ROOT / "ssp" / "scenario3.json"
OTHER_PYTHONS = ("3.10", "3.12", "3.13")
STOP, STEP = 3.0, 0.01

# One script for every host: simulate an FMU with fmpy, record its log, write the result as JSON.
SIMULATE = r'''
import json, sys
from fmpy import simulate_fmu
fmu, start, out = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3]
said = []
result = simulate_fmu(fmu, stop_time=%r, step_size=%r, output_interval=%r, start_values=start,
                      debug_logging=True, logger=lambda *a: said.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])))
json.dump({"names": list(result.dtype.names), "rows": [list(map(float, r)) for r in result.tolist()],
           "log": said, "python": "%%d.%%d" %% sys.version_info[:2]}, open(out, "w"))
''' % (STOP, STEP, STEP)


def pyenv_python(minor: str) -> str | None:
    found = sorted(glob.glob(os.path.expanduser(f"~/.pyenv/versions/{minor}.*/bin/python{minor}")))
    return found[-1] if found else None


@pytest.fixture(scope="session")
def other_hosts(tmp_path_factory):
    """A fresh venv with fmpy for each other Python minor version this machine has, made once."""
    base = tmp_path_factory.mktemp("other-pythons")
    hosts = {}
    for minor in OTHER_PYTHONS:
        python = pyenv_python(minor)
        if python is None:
            continue
        folder = base / minor
        subprocess.run([python, "-m", "venv", str(folder)], check=True, timeout=300)
        done = subprocess.run([folder / "bin" / "python", "-m", "pip", "install", "-q", "--disable-pip-version-check",
                               "fmpy>=0.3.32,<0.4"], capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stderr[-2000:]
        hosts[minor] = folder / "bin" / "python"
    return hosts


def simulate_in(python, name, tmp_path, env=None):
    inputs = {k: v for k, v in CASES[name][0].items()}
    out = tmp_path / f"{name}-{Path(str(python)).parent.parent.name}.json"
    script = tmp_path / "simulate.py"
    script.write_text(SIMULATE)
    run = subprocess.run([str(python), str(script), str(fmu_path(name)), json.dumps(inputs), str(out)],
                         capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    """Each FMU simulated by fmpy in this interpreter, in process."""
    tmp = tmp_path_factory.mktemp("in-process")
    env = {k: v for k, v in os.environ.items() if k != "FMU_OUT_OF_PROCESS"}
    return {name: simulate_in(sys.executable, name, tmp, env) for name in CASES}


@pytest.mark.parametrize("minor", OTHER_PYTHONS)
@pytest.mark.parametrize("name", list(CASES))
def test_fmpy_in_another_python_runs_each_fmu_out_of_process_bit_for_bit(other_hosts, in_process, name, minor,
                                                                        tmp_path):
    if minor not in other_hosts:
        pytest.skip(f"no Python {minor} under pyenv on this machine")
    theirs = simulate_in(other_hosts[minor], name, tmp_path)
    ours = in_process[name]
    assert theirs["python"] == minor and theirs["names"] == ours["names"]
    assert any(f"runs out of process: the host runs Python {minor}" in line for line in theirs["log"]), theirs["log"][:5]
    assert not any("out of process" in line for line in ours["log"])
    a, b = np.array(theirs["rows"]), np.array(ours["rows"])
    assert a.shape == b.shape == (int(round(STOP / STEP)) + 1, len(ours["names"]))
    assert np.array_equal(a, b), np.max(np.abs(a - b))


def test_out_of_process_when_asked_in_a_c_host_misuse_refusals_and_results_as_in_process(host, tmp_path):
    """FMU_OUT_OF_PROCESS=1 in the C host: every call crosses to the model process, and the
    answers are the in-process ones, the refusals' words included (a NULL array, a wrong GUID,
    fmi2Reset, a parameter refused at initialization)."""
    from fmpy import extract
    from components import registry
    for name in registry.one_per_role():
        folder = Path(extract(str(fmu_path(name)), str(tmp_path / name)))
        inputs, (parameter, bad) = CASES[name]
        args = host_args(name, folder, inputs, real_outputs(name))
        near = subprocess.run([str(host), *args], env={}, capture_output=True, text=True, timeout=120)
        far = subprocess.run([str(host), *args], env={"FMU_OUT_OF_PROCESS": "1"}, capture_output=True, text=True,
                             timeout=120)
        assert near.returncode == far.returncode == 0, far.stderr[-2000:]
        assert far.stdout == near.stdout and len(far.stdout.splitlines()) == 1000
        misuse = host_args(name, folder, inputs, real_outputs(name)[:2], ["--misuse"])
        misuse[3] = "50"
        near = subprocess.run([str(host), *misuse], env={}, capture_output=True, text=True, timeout=120)
        far = subprocess.run([str(host), *misuse], env={"FMU_OUT_OF_PROCESS": "1"}, capture_output=True, text=True,
                             timeout=120)
        assert far.returncode == 0, far.stderr[-2000:]
        said = far.stderr.replace(f"[0 logAll] host: {name} runs out of process: asked for (FMU_OUT_OF_PROCESS=1)\n", "")
        assert said != far.stderr  # it says so, once per instance
        assert said == near.stderr and "a NULL array of value references or values" in said
        refused = host_args(name, folder, {**inputs, parameter: bad}, [], ["--refused", "--repeat", "3"])
        far = subprocess.run([str(host), *refused], env={"FMU_OUT_OF_PROCESS": "1"}, capture_output=True, text=True,
                             timeout=120)
        assert far.returncode == 0 and far.stderr.count(f"'{parameter}'") == 3, far.stderr[-2000:]


def children_of(pid: int) -> list[int]:
    """The process ids whose parent is ``pid`` (from /proc)."""
    found = []
    for status in glob.glob("/proc/[0-9]*/status"):
        try:
            text = Path(status).read_text()
        except OSError:
            continue
        ppid = next((line.split()[1] for line in text.splitlines() if line.startswith("PPid:")), None)
        if ppid == str(pid):
            found.append(int(status.split("/")[2]))
    return found


def model_processes(pid: int) -> dict[str, int]:
    """The FMU model processes among ``pid``'s children: {model identifier: pid}."""
    found = {}
    for child in children_of(pid):
        try:
            argv = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        binary = next((a for a in argv[1:] if a.endswith(b".so") and b"ld-linux" not in a), None)
        if any(a.endswith(b"fmu_server") for a in argv) and binary is not None:  # (not one caught mid-exec)
            found[Path(binary.decode()).stem] = child
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "State:\tZ" not in state


def start_out_of_process_run(tmp_path, extra_env=None):
    out = tmp_path / "run.mcap"
    env = {**os.environ, "FMU_OUT_OF_PROCESS": "1", **(extra_env or {})}
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(SCENARIO3), "-o", str(out),
                             "--stop-time", "100000", "-q"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    partial = out.with_name(f"{out.name}.{proc.pid}.partial")
    try:
        while time.monotonic() < deadline:
            found = model_processes(proc.pid)
            if len(found) == 4 and partial.exists() and partial.stat().st_size > 150_000:
                return proc, out, found
            if proc.poll() is not None:
                pytest.fail(f"run ended early: {proc.communicate()}")
            time.sleep(0.05)
        pytest.fail("the run did not start its four model processes and its log within 120 s")
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)  # a failed start leaves no run behind (its model processes follow)
        proc.wait()
        raise


def test_a_killed_model_process_ends_the_run_within_two_seconds_with_its_cause_and_the_log(tmp_path):
    proc, out, models = start_out_of_process_run(tmp_path)
    os.kill(models["Allocator"], signal.SIGKILL)
    killed = time.monotonic()
    stdout, stderr = proc.communicate(timeout=60)
    ended = time.monotonic() - killed
    assert proc.returncode == 1, stderr
    assert "model process was killed by signal 9" in stderr, stderr[-2000:]
    assert ended < 2.0 + 1.0, ended  # the fmi2Error within 2 s, the log finished after it
    plant = read_channels(out, ["/plant"])["/plant"]
    assert len(plant["t"]) > 100 and np.allclose(np.diff(plant["t"]), 0.01)  # every step before it
    assert info(out)["channels"]["/plant"] == len(plant["t"])
    time.sleep(0.5)
    assert not any(alive(p) for p in models.values()), {k: alive(p) for k, p in models.items()}


def test_a_hung_model_process_is_killed_after_the_call_timeout_with_its_cause(tmp_path):
    proc, out, models = start_out_of_process_run(tmp_path, {"FMU_CALL_TIMEOUT": "1"})
    os.kill(models["Plant"], signal.SIGSTOP)
    stopped = time.monotonic()
    stdout, stderr = proc.communicate(timeout=60)
    assert time.monotonic() - stopped < 1.0 + 2.0
    assert proc.returncode == 1
    assert "did not answer fmi2DoStep within 1 s (FMU_CALL_TIMEOUT) and was killed" in stderr, stderr[-2000:]
    assert len(read_channels(out, ["/plant"])["/plant"]["t"]) > 100
    time.sleep(0.5)
    assert not any(alive(p) for p in models.values())


def test_model_processes_end_when_their_host_is_killed(tmp_path):
    proc, out, models = start_out_of_process_run(tmp_path)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and any(alive(p) for p in models.values()):
        time.sleep(0.05)
    assert not any(alive(p) for p in models.values()), "model processes outlived their host"


def test_scenario3_out_of_process_equals_the_in_process_run(tmp_path):
    """The whole loop with every FMU in a model process of its own: the same log payloads."""
    env = {k: v for k, v in os.environ.items() if k != "FMU_OUT_OF_PROCESS"}
    for label, extra in (("near", {}), ("far", {"FMU_OUT_OF_PROCESS": "1"})):
        done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(SCENARIO3), "--stop-time", "20", "-q",
                               "-o", str(tmp_path / f"{label}.csv")], cwd=ROOT, env={**env, **extra},
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
    near, far = (tmp_path / "near.csv").read_text(), (tmp_path / "far.csv").read_text()
    assert far == near and len(near.splitlines()) == 2002


@pytest.fixture(scope="session")
def orchestrator_in_312(tmp_path_factory):
    """The project installed as pip installs it (its wheel built for 3.12, its dependencies) in a
    fresh Python 3.12 venv: about a minute and a half."""
    python = pyenv_python("3.12")
    if python is None:
        pytest.skip("no Python 3.12 under pyenv on this machine")
    folder = tmp_path_factory.mktemp("orchestrator-3.12") / "venv"
    subprocess.run([python, "-m", "venv", str(folder)], check=True, timeout=300)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "FMU_OUT_OF_PROCESS")}
    done = subprocess.run([folder / "bin" / "python", "-m", "pip", "install", "-q", "--disable-pip-version-check",
                           str(ROOT)], capture_output=True, text=True, timeout=1800, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    return folder / "bin" / "python", env


def test_the_orchestrator_in_python_312_runs_scenario3_from_fmus_built_with_311(orchestrator_in_312, tmp_path):
    python, env = orchestrator_in_312
    theirs, ours = tmp_path / "in-3.12.csv", tmp_path / "in-3.11.csv"
    # from an empty folder, the checkout's system file and its FMUs (built by this 3.11 session)
    run = subprocess.run([str(python), "-m", "orchestrator", "run", str(SCENARIO3), "--no-build", "--stop-time", "20",
                          "-q", "-o", str(theirs)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    version = subprocess.run([str(python), "-m", "orchestrator", "--version"], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=120).stdout
    assert "Python 3.12" in version, version
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(SCENARIO3), "--stop-time", "20", "-q",
                           "-o", str(ours)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    a = np.genfromtxt(theirs, delimiter=",", names=True)
    b = np.genfromtxt(ours, delimiter=",", names=True)
    assert a.dtype.names == b.dtype.names and len(a) == len(b) == 2001
    for name in b.dtype.names:
        assert np.all(np.isfinite(b[name])) and np.max(np.abs(a[name] - b[name])) <= 1e-12, name


SIMULATE_SSP = r'''
import json, sys
from fmpy.ssp.simulation import simulate_ssp
result = simulate_ssp(sys.argv[1], stop_time=10.0, step_size=0.01)
json.dump({"names": list(result.dtype.names), "rows": [[float(x) for x in r] for r in result.tolist()]},
          open(sys.argv[2], "w"))
'''


@pytest.fixture(scope="module")
def scenario3_ssp(tmp_path_factory):
    """Scenario 3 exported as SSP (FMUs built with this Python), and fmpy's own SSP master's run of
    it here, in process."""
    from orchestrator.cli import main
    tmp = tmp_path_factory.mktemp("ssp")
    archive = tmp / "scenario3.ssp"
    assert main(["export-ssp", str(SCENARIO3), "-o", str(archive)]) == 0
    script = tmp / "simulate_ssp.py"
    script.write_text(SIMULATE_SSP)
    env = {k: v for k, v in os.environ.items() if k != "FMU_OUT_OF_PROCESS"}
    subprocess.run([sys.executable, str(script), str(archive), str(tmp / "here.json")], check=True, env=env,
                   timeout=600)
    return archive, script, json.loads((tmp / "here.json").read_text())


@pytest.mark.parametrize("minor", OTHER_PYTHONS)
def test_fmpy_in_another_python_simulates_scenario3s_system_as_here(other_hosts, scenario3_ssp, minor, tmp_path):
    """fmpy's SSP master (simulate_ssp) in Python 3.10/3.12/3.13 runs the exported scenario 3, its
    four FMUs out of process: every connector's values equal the same master's run here."""
    if minor not in other_hosts:
        pytest.skip(f"no Python {minor} under pyenv on this machine")
    archive, script, here = scenario3_ssp
    out = tmp_path / "there.json"
    run = subprocess.run([str(other_hosts[minor]), str(script), str(archive), str(out)], capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    there = json.loads(out.read_text())
    a, b = np.array(there["rows"]), np.array(here["rows"])
    assert there["names"] == here["names"] and a.shape == b.shape == (1001, len(here["names"]))
    psi = here["names"].index("plant.psi")
    assert np.ptp(b[:, psi]) > 0.1  # the loop turns the vehicle: not a comparison of zeros
    assert np.max(np.abs(a - b)) <= 1e-12, np.max(np.abs(a - b))
