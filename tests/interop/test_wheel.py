"""Installed from its wheel into a fresh venv and used from an empty folder, as users of FMPy use
it: the versions, the shipped files, the main run, a CSV equal to the API's values, one FMU alone
equal to fmpy's ``simulate_fmu``, ``reproduce`` with its claims, and nothing written into
site-packages. It builds the wheel and installs it with its dependencies (from the package index
or pip's cache: about a minute), then runs ``reproduce`` (a few minutes)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fmu_harness import ROOT
from fmu_harness import run_checked as _run


@pytest.fixture(scope="module")
def installed(wheel_venv, tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel-use")
    work = base / "work"
    work.mkdir()
    env = {**wheel_venv["env"], "XDG_CACHE_HOME": str(base / "cache")}
    return {**wheel_venv, "work": work, "env": env, "cache": base / "cache", "before": _files(wheel_venv["site"])}


def _files(site: Path) -> dict[str, int]:
    # Python's own bytecode cache (__pycache__/*.pyc) is the interpreter's doing, not ours
    return {str(p.relative_to(site)): p.stat().st_mtime_ns for p in site.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def test_the_wheel_runs_everything_from_an_empty_folder(installed):
    py, work, env = installed["python"], installed["work"], installed["env"]
    for module in ("orchestrator", "auv_study"):
        line = _run([py, "-m", module, "--version"], work, env).stdout
        assert line.startswith(f"{module} ") and "fmpy " in line and "piqp " in line and "Python " in line
    _run([py, "-m", "auv_study", "examples", "-o", "ex"], work, env)
    assert (work / "ex" / "scenario3.json").is_file() and (work / "ex" / "campaigns" / "speed-step.json").is_file()

    # the main job, from the shipped files; the FMUs are built into the user's cache on first use
    out = _run([py, "-m", "orchestrator", "run", "ex/scenario3.json"], work, env)
    assert "-> runs/scenario3.mcap" in out.stdout and (work / "runs" / "scenario3.mcap").is_file()
    fmus = work / "ex" / "fmus"  # the examples folder carries its FMUs, whatever the cache
    assert (fmus / "Plant.fmu").is_file() and not (installed["cache"] / "auv-heading-cosim").exists()

    # a system's run to CSV, bit for bit the API's values in the same install
    _run([py, "-m", "orchestrator", "run", "ex/scenario3.json", "--stop-time", "20", "-o", "s3.csv", "-q"], work, env)
    dump = _run([py, "-c", "import orchestrator, json; r = orchestrator.simulate('ex/scenario3.json', stop_time=20); "
                           "print(json.dumps({'time': r.time.tolist(), **{k: v.tolist() for k, v in r.signals.items()}}))"],
                work, env).stdout
    api = json.loads(dump)
    table = pd.read_csv(work / "s3.csv")
    assert list(table.columns) == list(api)
    for name, values in api.items():
        assert np.all(np.isfinite(values)), name  # compared exactly: no NaN on both sides
        assert np.array_equal(table[name].to_numpy(), np.asarray(values, dtype=float)), name

    # one FMU alone, against fmpy's simulate_fmu of the same FMU and input
    _run([py, "-m", "orchestrator", "run", fmus / "Plant.fmu", "--stop-time", "5", "--set", "delta_cmd=0.1",
          "-o", "p.csv", "-q"], work, env)
    dump = _run([py, "-c", "from fmpy import simulate_fmu; import json, sys; r = simulate_fmu(sys.argv[1], stop_time=5, "
                           "step_size=0.01, output_interval=0.01, start_values={'delta_cmd': 0.1}); "
                           "print(json.dumps({n: r[n].tolist() for n in r.dtype.names}))", fmus / "Plant.fmu"], work, env).stdout
    theirs, ours = json.loads(dump), pd.read_csv(work / "p.csv")
    assert len(ours) == len(theirs["time"]) == 501
    for name, values in theirs.items():
        column = "time" if name == "time" else f"Plant.{name}"
        # equal to round-off: fmpy steps by differences of its grid points (tests/master/test_outputs.py)
        assert np.allclose(ours[column].to_numpy(), values, rtol=1e-12, atol=1e-13), name

    # the README's API example, run as written from this folder
    readme = (ROOT / "README.md").read_text()
    snippet = readme.split("## Python API", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    _run([py, "-m", "auv_study", "examples", "-o", "work"], work, env)
    said = _run([py, "-c", snippet + "\nprint('psi', float(psi[-1]), len(df))"], work, env).stdout
    assert said.startswith("True ") and "psi " in said, said
    assert abs(float(said.split("psi ")[1].split()[0]) + math.radians(60)) < math.radians(1), said  # on -60 deg

    # the paper's comparison, with its figures, from the shipped files
    _run([py, "-m", "auv_study", "reproduce"], work, env, timeout=3000)
    summary = (work / "runs" / "reproduce" / "summary.md").read_text()
    claims = summary.split("## The paper's claims", 1)[1].split("##", 1)[0]
    assert claims.count("| yes |") == 8 and claims.count("| **no** |") == 2
    assert (work / "runs" / "reproduce" / "figures" / "scenario3_heading.png").is_file()

    # nothing of the above wrote into site-packages
    after = _files(installed["site"])
    assert after == installed["before"], sorted(set(after.items()) ^ set(installed["before"].items()))[:10]


def test_the_wheel_needs_no_compiler_for_its_fmus_the_stepper_or_self_contained_fmus(wheel_venv, tmp_path):
    """The wheel as pip builds it carries the native layer and the C stepper compiled: with no
    cc, gcc or c99 on PATH (only the venv's own bin), the examples, a run and self-contained FMUs
    work with not a word of warning, the FMUs carry the native layer and the C stepper steps."""
    py = wheel_venv["python"]
    env = {**wheel_venv["env"], "PATH": str(Path(py).parent), "XDG_CACHE_HOME": str(tmp_path / "cache")}
    work = tmp_path / "work"
    work.mkdir()
    tools = _run([py, "-c", "import shutil; print([shutil.which(t) for t in ('cc', 'gcc', 'c99')])"], work, env)
    assert tools.stdout.strip() == "[None, None, None]"
    _run([py, "-m", "auv_study", "examples", "-o", "ex"], work, env)
    run = _run([py, "-m", "orchestrator", "run", "ex/scenario3.json", "--stop-time", "5", "-o", "s3.csv", "-q"], work,
               env)
    said = [line for line in run.stderr.splitlines() if not line.startswith("building ")]
    assert said == [], run.stderr  # no fallback said: nothing fell back
    stamp = json.loads((work / "ex" / "fmus" / ".build-stamp.json").read_text())
    assert {entry["binary"] for entry in stamp.values()} == {"native"}, stamp
    stepper = _run([py, "-c", "from orchestrator.master import stepper; lib = stepper.library(); "
                              "print(lib is not None and '/prebuilt/' in lib._name)"], work, env)
    assert stepper.stdout.strip() == "True", stepper.stdout + stepper.stderr
    built = _run([py, "-m", "build_fmus", "--self-contained", "--dest", "sc", "Plant"], work, env)
    assert "self-contained" in built.stderr and "no C compiler" not in built.stderr, built.stderr
    check = _run([py, "-m", "build_fmus", "--check-runtime", "sc/Plant.fmu"], work, env)
    assert "on its own Python" in check.stdout, check.stdout
    # the self-contained plant runs in fmpy in this venv, as any FMU does
    same = _run([py, "-c", "from fmpy import simulate_fmu; r = simulate_fmu('sc/Plant.fmu', stop_time=1, "
                           "start_values={'delta_cmd': 0.1}); print(float(r['psi'][-1]))"], work, env)
    assert float(same.stdout.strip()) != 0.0


def test_an_installed_copy_whose_cache_cannot_be_written_says_so_in_one_line(wheel_venv, tmp_path):
    py = wheel_venv["python"]
    blocker = tmp_path / "cache-is-a-file"
    blocker.write_text("")
    env = {**wheel_venv["env"], "XDG_CACHE_HOME": str(blocker)}
    work = tmp_path / "work"
    work.mkdir()
    _run([py, "-m", "auv_study", "examples", "-o", "ex"], work, env)
    # a system naming the FMUs of the user's cache, as the study's commands do
    doc = json.loads((work / "ex" / "scenario3.json").read_text())
    for c in doc["components"]:
        c["fmu"] = str(blocker / "auv-heading-cosim" / "fmus" / Path(c["fmu"]).name)
    (work / "cached.json").write_text(json.dumps(doc))
    import subprocess
    run = subprocess.run([str(py), "-m", "orchestrator", "run", "cached.json", "-q"], cwd=work, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
    assert "cannot be built into" in run.stderr and "Not a directory" in run.stderr, run.stderr
    built = subprocess.run([str(py), "-m", "build_fmus"], cwd=work, env=env, capture_output=True, text=True,
                           timeout=600)
    assert built.returncode == 1 and "Traceback" not in built.stderr, built.stderr
    assert "cannot write the FMU folder" in built.stderr and "set XDG_CACHE_HOME to a writable folder" in built.stderr
    # the installed builder's help names itself and the cache, not the checkout's script and folder
    said = _run([py, "-m", "build_fmus", "--help"], work, env).stdout
    assert "usage: python -m build_fmus" in said and "the user's cache" in said
    assert "build_fmus.py" not in said and "checkout" not in said


def _size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink())


def test_a_core_install_runs_scenarios_and_names_the_extra_a_command_needs(wheel_core_venv, tmp_path):
    """The wheel without extras: no optimiser, campaign engine or Parquet, and scenarios still run;
    a command that needs an extra ends in one line naming it (exit 2), with nothing half written."""
    import subprocess
    py, site = wheel_core_venv["python"], wheel_core_venv["site"]
    env = {**wheel_core_venv["env"], "XDG_CACHE_HOME": str(tmp_path / "cache")}
    for heavy in ("casadi", "pyarrow", "dask", "distributed", "SALib", "foxglove"):
        assert not (site / heavy).exists(), heavy
    print(f"core install: site-packages {_size(site) / 1e6:.0f} MB")
    work = tmp_path / "work"
    work.mkdir()
    _run([py, "-m", "auv_study", "examples", "-o", "ex"], work, env)
    run = _run([py, "-m", "orchestrator", "run", "ex/scenario3.json", "-o", "s3.csv", "-q"], work, env)
    assert (work / "s3.csv").stat().st_size > 100_000, run.stderr
    _run([py, "-m", "orchestrator", "run", "ex/scenario3.json", "--stop-time", "5", "-q"], work, env)
    _run([py, "-m", "auv_study", "metrics", "runs/scenario3.mcap"], work, env)

    def refused(*command, extra):
        done = subprocess.run([str(py), *map(str, command)], cwd=work, env=env, capture_output=True, text=True,
                              timeout=600)
        assert done.returncode == 2 and "Traceback" not in done.stderr, (command, done.stderr)
        assert f'pip install "auv-heading-cosim[{extra}]"' in done.stderr, (command, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    refused("-m", "orchestrator", "run", "ex/scenario3.json", "-o", "s3.parquet", extra="parquet")
    assert not (work / "s3.parquet").exists()
    refused("-m", "orchestrator", "convert", "runs/scenario3.mcap", "-o", "s3.parquet", extra="parquet")
    refused("-m", "orchestrator", "campaign", "validate", "ex/campaigns/speed-step.json", extra="campaigns")
    refused("-m", "orchestrator", "campaign", "run", "ex/campaigns/speed-step.json", "-o", "c", extra="campaigns")
    assert not (work / "c").exists()
    refused("-m", "auv_study", "bound", "--step-deg", "10", extra="study")
    refused("-m", "orchestrator", "run", "ex/scenario3.json", "--live", "0", extra="live")
    refused("-m", "auv_study", "robustness", "-o", "r", extra="campaigns")
    api = subprocess.run([str(py), "-c", "from orchestrator import campaigns; campaigns.load('ex/campaigns/speed-step.json')"],
                         cwd=work, env=env,
                         capture_output=True, text=True, timeout=300)
    assert api.returncode == 1 and "MissingExtra" in api.stderr and "[campaigns]" in api.stderr, api.stderr
