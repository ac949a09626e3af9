"""Self-contained FMUs (``build_fmus.py --self-contained``) on a colleague's machine: a mount
namespace (``unshare -m``) in which the build interpreter's prefix and every venv of the build are
hidden, (a) with the distribution's own Python 3.11 left, (b) with no Python library or standard
library at all. The C host of tests/native runs each FMU there under ``env -i``; its outputs must
equal the same model run in process in the build venv (fmpy through the orchestrator's driver, the
FMUs of fmus/), bit for bit."""
from __future__ import annotations

import glob
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

import build_fmus
from fmu_harness import ROOT, FmuUnderTest, fmu_path
from test_c_host import AWKWARD, CASES, H, STEPS, host_args, real_outputs

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the native layer is linux64")


def _can_unshare() -> bool:
    try:
        return subprocess.run(["unshare", "-m", "true"], capture_output=True, timeout=30).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


@pytest.fixture(scope="module")
def self_contained(tmp_path_factory):
    """The six FMUs built self-contained, once, and unpacked into a folder with an awkward name."""
    dest = tmp_path_factory.mktemp("self-contained")
    build_fmus.build(dest, self_contained=True, quiet=True)
    base = tmp_path_factory.mktemp("unpacked") / AWKWARD
    unpacked = {name: Path(extract(str(dest / f"{name}.fmu"), str(base / name))) for name in CASES}
    return {"dest": dest, "unpacked": unpacked}


def hidden_paths(no_python_at_all: bool) -> list[str]:
    """What a colleague's machine does not have: the build's interpreter and venvs; with
    ``no_python_at_all`` also every Python library and standard library of the distribution."""
    hide = {sys.prefix, sys.base_prefix, os.path.realpath(sys.base_prefix)}
    pyenv = os.path.expanduser("~/.pyenv")
    if os.path.isdir(pyenv):
        hide.add(pyenv)
    if no_python_at_all:
        hide |= set(glob.glob("/usr/lib/python3*")) | set(glob.glob("/usr/local/lib/python3*"))
        hide |= set(glob.glob("/usr/lib/x86_64-linux-gnu/libpython3*")) | set(glob.glob("/usr/local/lib/libpython3*"))
        hide |= set(glob.glob("/usr/bin/python3*")) | set(glob.glob("/usr/local/bin/python3*"))
    hide = {os.path.realpath(p) for p in hide if os.path.exists(p)}  # a link's target: the link leads nowhere
    # a folder inside another hidden one is hidden with it (and could not be mounted on after it)
    return sorted(p for p in hide if not any(p != q and p.startswith(q.rstrip("/") + "/") for q in hide))


def on_colleagues_machine(command: list[str], no_python_at_all: bool, env: dict | None = None,
                          timeout: float = 300) -> subprocess.CompletedProcess:
    """``command`` in a mount namespace where ``hidden_paths`` are empty (folders: an empty tmpfs;
    files: /dev/null), with only ``env`` in its environment."""
    mounts = []
    for path in hidden_paths(no_python_at_all):
        kind = "-t tmpfs none" if os.path.isdir(path) and not os.path.islink(path) else "--bind /dev/null"
        mounts.append(f"mount {kind} {_quote(path)}")
    script = " && ".join(mounts + ["exec env -i " + " ".join(f"{k}={_quote(v)}" for k, v in (env or {}).items())
                                   + " " + " ".join(_quote(str(c)) for c in command)])
    return subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=timeout)


def _quote(text: str) -> str:
    return "'" + str(text).replace("'", "'\\''") + "'"


@pytest.fixture(scope="module")
def in_process():
    """Each FMU's outputs run in process in the build venv (the FMUs of fmus/, no bundle)."""
    results = {}
    for name, (inputs, _) in CASES.items():
        outputs = real_outputs(name)
        fmu = FmuUnderTest(fmu_path(name), **inputs).initialize()
        results[name] = np.array([[row[o] for o in outputs] for row in fmu.run(STEPS * H, H, tuple(outputs))])
        fmu.close()
    return results


@pytest.mark.parametrize("no_python_at_all", [False, True], ids=["distribution-python-left", "no-python"])
@pytest.mark.parametrize("name", list(CASES))
def test_a_self_contained_fmu_runs_on_a_colleagues_machine_bit_for_bit(self_contained, host, in_process, name,
                                                                      no_python_at_all):
    if not _can_unshare():
        pytest.skip("unshare -m is not allowed here (needs root or user namespaces)")
    inputs, _ = CASES[name]
    folder = self_contained["unpacked"][name]
    run = on_colleagues_machine([host, *host_args(name, folder, inputs, real_outputs(name))], no_python_at_all)
    assert run.returncode == 0, run.stderr[-3000:]
    rows = np.array([[float(x) for x in line.split(",")] for line in run.stdout.splitlines()])
    assert rows.shape == (STEPS, 1 + len(real_outputs(name)))
    assert np.array_equal(rows[:, 1:], in_process[name]), np.max(np.abs(rows[:, 1:] - in_process[name]))


def test_the_distribution_python_is_there_in_the_first_colleagues_machine_and_gone_in_the_second():
    """The two machines differ as they claim: the test above would prove nothing if (a) still had
    the build's interpreter, or if (b) had any Python left."""
    if not _can_unshare():
        pytest.skip("unshare -m is not allowed here")
    count = ("cat /usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0 2>/dev/null | wc -c; "
             "ls /usr/lib/python3.11 2>/dev/null | wc -l; "
             f"find {_quote(sys.base_prefix)} {_quote(sys.prefix)} -mindepth 1 2>/dev/null | wc -l")
    gone = on_colleagues_machine(["/bin/sh", "-c", count], no_python_at_all=True)
    assert gone.returncode == 0 and gone.stdout.split() == ["0", "0", "0"], gone.stdout + gone.stderr
    left = on_colleagues_machine(["/bin/sh", "-c", count], no_python_at_all=False)
    library, stdlib, build = (int(x) for x in left.stdout.split())
    assert build == 0, left.stdout
    if not os.path.isdir("/usr/lib/python3.11/encodings"):
        pytest.skip("this machine has no distribution Python 3.11: machine (a) is machine (b)")
    assert library > 1_000_000 and stdlib > 100, left.stdout


def test_the_machines_python_variables_do_not_leak_into_a_self_contained_fmu(self_contained, host, in_process, tmp_path):
    """PYTHONHOME, PYTHONPATH and a user site of the machine's are not read: a PYTHONPATH whose
    numpy and math raise at import changes nothing."""
    if not _can_unshare():
        pytest.skip("unshare -m is not allowed here")
    poison = tmp_path / "poison"
    for module in ("numpy", "math", "piqp", "dataclasses"):
        (poison / module).mkdir(parents=True)
        (poison / module / "__init__.py").write_text("raise ImportError('the machine\\'s PYTHONPATH leaked in')\n")
    env = {"PYTHONPATH": str(poison), "PYTHONHOME": str(poison), "PYTHONUSERBASE": str(poison),
           "PYTHONSTARTUP": str(poison / "numpy" / "__init__.py"), "HOME": str(tmp_path), "LANG": "de_DE.ISO-8859-1"}
    for name in ("Allocator", "Plant"):
        inputs, _ = CASES[name]
        folder = self_contained["unpacked"][name]
        run = on_colleagues_machine([host, *host_args(name, folder, inputs, real_outputs(name))], True, env)
        assert run.returncode == 0, run.stderr[-3000:]
        rows = np.array([[float(x) for x in line.split(",")] for line in run.stdout.splitlines()])
        assert np.array_equal(rows[:, 1:], in_process[name])


@pytest.mark.parametrize("name", ["Allocator", "Reference"])
def test_refusals_misuse_and_reset_work_with_only_the_bundled_standard_library(self_contained, host, name):
    """The error paths (a refused parameter, NULL arrays, fmi2Reset, a wrong GUID) import what a
    normal run does not; they must find it in the bundle."""
    if not _can_unshare():
        pytest.skip("unshare -m is not allowed here")
    inputs, (parameter, bad) = CASES[name]
    folder = self_contained["unpacked"][name]
    misuse = on_colleagues_machine([host, *host_args(name, folder, inputs, real_outputs(name)[:2], ["--misuse"])], True)
    assert misuse.returncode == 0, misuse.stderr[-3000:]
    assert "a NULL array of value references or values" in misuse.stderr
    refused = on_colleagues_machine([host, *host_args(name, folder, {**inputs, parameter: bad}, [],
                                                      ["--refused", "--repeat", "3"])], True)
    assert refused.returncode == 0, refused.stderr[-3000:]
    assert refused.stderr.count(f"'{parameter}'") == 3, refused.stderr[-3000:]


def test_a_python_host_of_the_same_version_without_numpy_finds_the_bundled_one(self_contained):
    """The build interpreter itself as a bare host (``-I -S``), its venv hidden: the allocator's
    numpy and piqp come from the FMU's bundle, not from the build machine's folders."""
    if not _can_unshare():
        pytest.skip("unshare -m is not allowed here")
    folder = self_contained["unpacked"]["Allocator"]
    md = read_model_description(str(folder / "modelDescription.xml"))
    python = Path(sys.base_prefix) / "bin" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    script = (f"mount -t tmpfs none {_quote(sys.prefix)} && exec env -i {_quote(str(python))} -I -S "
              f"{_quote(str(ROOT / 'components' / 'fmukit' / 'native' / 'py_host.py'))} {_quote(str(folder))} "
              f"{md.coSimulation.modelIdentifier} {md.guid}")
    if sys.prefix == sys.base_prefix:
        pytest.skip("the tests do not run in a venv: there is no build venv to hide")
    run = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-3000:]


def test_the_bundle_holds_what_each_fmu_imports_and_the_plant_no_numpy(self_contained):
    sizes = {}
    for name in CASES:
        fmu = self_contained["dest"] / f"{name}.fmu"
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            record = z.read("resources/python-runtime.txt").decode()
        sizes[name] = fmu.stat().st_size
        has_numpy = any(n.startswith("resources/python/site-packages/numpy/") for n in names)
        assert has_numpy == (name == "Allocator"), name
        assert any(n.startswith("resources/python/lib/libpython") for n in names)
        assert ("packages=numpy piqp" in record) == (name == "Allocator"), record
        assert "path=" not in record.replace("bundle_path=", ""), record  # no folder of the build machine searched
    assert sizes["Plant"] < 8e6 and sizes["Allocator"] < 30e6, sizes


def test_the_stamp_records_the_runtime_and_a_self_contained_fmu_serves_a_plain_request(self_contained):
    dest = self_contained["dest"]
    assert build_fmus.outdated(dest) == [] and build_fmus.outdated(dest, self_contained=True) == []
    plain = ROOT / "fmus"
    assert set(build_fmus.outdated(plain, self_contained=True)) == set(CASES)  # the plain ones lack a runtime


def test_the_build_refuses_an_interpreter_without_a_shared_library(monkeypatch):
    import sysconfig
    from components.fmukit import bundle as python_bundle
    real = sysconfig.get_config_var
    monkeypatch.setattr(sysconfig, "get_config_var",
                        lambda key: {"LDLIBRARY": "libpython3.11.a", "INSTSONAME": "libpython3.11.a"}.get(key, real(key)))
    with pytest.raises(SystemExit) as refused:
        build_fmus.build(Path("/nonexistent/never-made"), ("Plant",), self_contained=True, quiet=True)
    said = str(refused.value)
    assert "--self-contained needs a Python built with its shared library (--enable-shared)" in said
    assert sys.executable in said and not Path("/nonexistent/never-made").exists()


def test_export_ssp_self_contained_carries_runtimes_and_runs_as_the_plain_export(tmp_path, capsys):
    import json as _json
    from orchestrator.cli import main
    scenario = ROOT / "ssp" / "scenario3.json"
    plain, own = tmp_path / "plain.ssp", tmp_path / "own.ssp"
    assert main(["export-ssp", str(scenario), "-o", str(plain)]) == 0
    assert main(["export-ssp", str(scenario), "-o", str(own), "--self-contained"]) == 0
    with zipfile.ZipFile(own) as archive:
        inside = [n for n in archive.namelist() if n.endswith(".fmu")]
        assert len(inside) == 4
        for name in inside:
            with zipfile.ZipFile(archive.open(name)) as fmu:
                assert any(n.startswith("resources/python/lib/libpython") for n in fmu.namelist()), name
    for archive in (plain, own):
        assert main(["run", str(archive), "--stop-time", "5", "-q", "-o", str(archive.with_suffix(".csv"))]) == 0
    assert plain.with_suffix(".csv").read_text() == own.with_suffix(".csv").read_text()
    # an FMU that no builder knows cannot be made self-contained: said, naming it
    doc = _json.loads(scenario.read_text())
    other = tmp_path / "Stranger.fmu"
    other.write_bytes(fmu_path("Plant").read_bytes())
    for comp in doc["components"]:
        comp["fmu"] = str(other if comp["name"] == "plant" else (scenario.parent / comp["fmu"]).resolve())
    system = tmp_path / "stranger.json"
    system.write_text(_json.dumps(doc))
    capsys.readouterr()
    assert main(["export-ssp", str(system), "-o", str(tmp_path / "x.ssp"), "--self-contained"]) == 2
    assert "Stranger.fmu: no FMU builder of this installation makes it self-contained" in capsys.readouterr().err
    assert not (tmp_path / "x.ssp").exists()
