"""The FMUs in a host that is not Python: tests/native/fmi_host.c, compiled here, run under
``env -i`` (no LD_PRELOAD, PYTHONHOME or PYTHONPATH), from folders whose names hold the characters
a file system allows and URIs must encode; its outputs against the same FMU driven by fmpy."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from components import registry
from fmu_harness import ROOT, FmuUnderTest, fmu_path

STEPS, H = 1000, 0.01
# Per FMU: inputs held constant (as start values) and a parameter its FMU refuses at initialization.
CASES = {f.name: (f.exercise, f.refused) for f in registry.FMUS}
AWKWARD = "a=b c%41#d'e\"f é"  # '=', a space, '%', '#', quotes, non-ASCII


@pytest.fixture(scope="module")
def unpacked(tmp_path_factory):
    base = tmp_path_factory.mktemp("fmus") / AWKWARD
    return {name: Path(extract(str(fmu_path(name)), str(base / name))) for name in CASES}


def host_args(name, folder, values, outputs, extra=()):
    """The C host's arguments for the FMU unpacked in ``folder`` (its own model description)."""
    md = read_model_description(str(Path(folder) / "modelDescription.xml"))
    vars_ = {v.name: v for v in md.modelVariables}
    args = [str(folder), md.coSimulation.modelIdentifier, md.guid, str(STEPS), str(H)]
    for key, value in values.items():
        v = vars_[key]
        kind = {"Real": "r", "Integer": "i", "Boolean": "b", "String": "s"}[v.type]
        text = str(int(value)) if kind == "b" else str(value)
        args += ["--set", f"{v.valueReference}:{kind}:{text}"]
    args += ["--out", ",".join(str(vars_[o].valueReference) for o in outputs)]
    return args + list(extra)


def real_outputs(name):
    md = read_model_description(str(fmu_path(name)))
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


@pytest.mark.skipif(sys.platform != "linux", reason="the native layer is linux64")
@pytest.mark.parametrize("name", list(CASES))
def test_misuse_by_a_c_host_is_fmi2error_reset_runs_again_and_a_wrong_guid_is_refused(host, unpacked, name):
    values, _ = CASES[name]
    args = host_args(name, unpacked[name], values, real_outputs(name)[:4], ["--misuse"])
    args[3] = "200"  # steps
    run = subprocess.run(["env", "-i", str(host), *args], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "a NULL array of value references or values" in run.stderr  # said, not only refused
    assert "the host passes the GUID {not-this-fmu}" in run.stderr


@pytest.mark.skipif(sys.platform != "linux", reason="the native layer is linux64")
@pytest.mark.parametrize("name", list(CASES))
def test_each_fmu_runs_in_a_c_host_with_no_environment_and_matches_fmpy(host, unpacked, name):
    inputs, _ = CASES[name]
    outputs = real_outputs(name)
    r = subprocess.run([str(host), *host_args(name, unpacked[name], inputs, outputs)], env={},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = np.array([[float(x) for x in line.split(",")] for line in r.stdout.splitlines()])
    assert rows.shape == (STEPS, 1 + len(outputs))
    fmu = FmuUnderTest(fmu_path(name), **inputs).initialize()
    expected = np.array([[row[o] for o in outputs] for row in fmu.run(STEPS * H, H, tuple(outputs))])
    fmu.close()
    assert np.array_equal(rows[:, 1:], expected), np.max(np.abs(rows[:, 1:] - expected))


@pytest.mark.parametrize("name", list(CASES))
def test_refused_instantiations_and_re_instantiation_in_one_process(host, unpacked, name):
    inputs, (parameter, bad) = CASES[name]
    refused = subprocess.run([str(host), *host_args(name, unpacked[name], {**inputs, parameter: bad}, [],
                                                    ["--refused", "--repeat", "10"])],
                             env={}, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 0, refused.stderr
    assert refused.stderr.count(f"'{parameter}'") == 10  # each refusal names the parameter
    again = subprocess.run([str(host), *host_args(name, unpacked[name], inputs, real_outputs(name)[:1],
                                                  ["--repeat", "5"])],
                           env={}, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr


def test_a_missing_python_runtime_is_a_null_instance_with_what_the_machine_needs(host, unpacked):
    env = {"FMU_PYTHON_LIBRARY": "/nonexistent/libpython3.11.so"}
    r = subprocess.run([str(host), *host_args("Plant", unpacked["Plant"], {}, ["psi"])], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "fmi2Instantiate returned NULL" in r.stderr
    assert "cannot load libpython" in r.stderr and "FMU_PYTHON_LIBRARY" in r.stderr and "numpy piqp" in r.stderr
    env = {"FMU_PYTHON_HOME": str(Path(sys.prefix))}  # a venv: no standard library there
    r = subprocess.run([str(host), *host_args("Plant", unpacked["Plant"], {}, ["psi"])], env=env,
                       capture_output=True, text=True, timeout=60)
    if sys.prefix != sys.base_prefix:
        assert r.returncode == 1 and "Python did not start" in r.stderr and "FMU_PYTHON_HOME" in r.stderr
    assert r.returncode in (0, 1) and "Fatal Python error" not in r.stderr


def test_refusing_and_succeeding_runs_of_the_orchestrator_from_an_awkward_temporary_folder(tmp_path):
    tmp = tmp_path / AWKWARD
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}
    ok = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(ROOT / "ssp" / "scenario1.json"), "-q",
                         "--stop-time", "2", "-o", str(tmp / "ok.mcap")], env=env, capture_output=True, text=True,
                        cwd=ROOT, timeout=120)
    assert ok.returncode == 0, ok.stderr
    refused = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(ROOT / "ssp" / "scenario1.json"), "-q",
                              "--set", "controller.switching=cubic", "-o", str(tmp / "bad.mcap")], env=env,
                             capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert refused.returncode == 1, refused.stderr
    assert "'switching' = 'cubic'" in refused.stderr


PY_HOST = ROOT / "components" / "fmukit" / "native" / "py_host.py"


def other_minor_python():
    """A Python of another minor version than this one, if the machine has one."""
    import glob
    mine = f"{sys.version_info.major}.{sys.version_info.minor}"
    candidates = [shutil.which(f"python3.{m}") for m in range(8, 16)]
    candidates += sorted(glob.glob(os.path.expanduser("~/.pyenv/versions/3.*/bin/python3")))
    for exe in filter(None, candidates):
        out = subprocess.run([exe, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                             capture_output=True, text=True)
        if out.returncode == 0 and out.stdout.strip() != mine:
            return exe, out.stdout.strip()
    return None, None


@pytest.mark.skipif(sys.platform != "linux", reason="the native layer is linux64")
def test_a_python_host_without_the_packages_finds_them_and_what_cannot_share_a_process_runs_out_of_it(unpacked):
    md = read_model_description(str(fmu_path("Plant")))
    args = [str(PY_HOST), str(unpacked["Plant"]), md.coSimulation.modelIdentifier, md.guid]
    mine = f"{sys.version_info.major}.{sys.version_info.minor}"
    # -I -S: no site-packages, so no numpy or piqp of the host's own (as in OMSimulator's venv)
    bare = subprocess.run([sys.executable, "-I", "-S", *args], capture_output=True, text=True, timeout=120)
    assert bare.returncode == 0 and bare.stdout.strip() == "ok", bare.stderr
    assert f"[mode] in process, in the host's Python {mine}" in bare.stderr
    # another numpy already imported cannot share the process: the model runs in a process of its own
    fake = subprocess.run([sys.executable, "-I", "-S", *args, "--fake-numpy", "1.0.0"], capture_output=True,
                          text=True, timeout=120)
    import numpy
    assert fake.returncode == 0 and fake.stdout.strip() == "ok", fake.stderr
    assert (f"[mode] out of process: the host process has imported numpy 1.0.0, and this FMU was built with numpy "
            f"{numpy.__version__}") in fake.stderr
    # --check-runtime --host-python says what happens, because it makes it happen
    check = [sys.executable, str(ROOT / "build_fmus.py"), "--check-runtime", str(fmu_path("Plant")), "--host-python"]
    said = subprocess.run([*check, sys.executable], capture_output=True, text=True, timeout=300)
    assert said.returncode == 0 and f"runs in the Python host {sys.executable}: in process" in said.stdout, \
        said.stdout + said.stderr
    other, version = other_minor_python()
    if other is None:
        pytest.skip("no Python of another minor version on this machine")
    there = subprocess.run([other, "-I", "-S", *args], capture_output=True, text=True, timeout=120)
    assert there.returncode == 0 and there.stdout.strip() == "ok", there.stderr
    way = f"out of process: the host runs Python {version}, and this FMU's model runs in Python {mine}"
    assert f"[mode] {way}" in there.stderr
    said = subprocess.run([*check, other], capture_output=True, text=True, timeout=300)
    assert said.returncode == 0 and way in said.stdout, said.stdout + said.stderr
