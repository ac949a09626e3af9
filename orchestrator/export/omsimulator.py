"""Running OpenModelica's OMSimulator on an FMU or an exported SSP, for comparison (the interop
matrix and tests/interop/test_omsimulator.py), as its users run it: its command line, or its Python API
in its own interpreter (OMSimulator's venv: its package, lxml and requests, nothing of ours).

Where it is: ``OMSIMULATOR_HOME`` (the install prefix: ``bin/OMSimulator``,
``lib/<arch>/OMSimulator``) and ``OMSIMULATOR_PYTHON`` (the interpreter of its venv), else
``OMSimulator`` on the PATH. docs/interop.md says how to build it here. Results come back as
OMSimulator writes them (CSV, 12 significant digits, each time once per event iteration: the
last row of each time is kept).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

# The Python API's script, run in OMSimulator's interpreter (argv: a JSON job).
_API_SCRIPT = r'''
import json, sys
job = json.loads(sys.argv[1])
from OMSimulator import FMU, SSP
if job["kind"] == "fmu":
    m = FMU(job["path"])
    m.instantiate()
else:
    m = SSP(job["path"]).instantiate()
    if job.get("step") is not None:
        m.setFixedStepSize(job["step"])
if job.get("stop") is not None:
    m.setStopTime(job["stop"])
m.setResultFile(job["result"])
for name, value in job.get("inputs", {}).items():
    m.setValue(name, value)
m.initialize()
m.simulate()
m.terminate()
m.delete()
'''


def command_line() -> Path | None:
    home = os.environ.get("OMSIMULATOR_HOME")
    exe = Path(home) / "bin" / "OMSimulator" if home else None
    if exe is not None and exe.is_file():
        return exe
    found = shutil.which("OMSimulator")
    return Path(found) if found else None


def python() -> Path | None:
    """OMSimulator's own interpreter, if it can import OMSimulator."""
    exe = os.environ.get("OMSIMULATOR_PYTHON")
    if not exe or not Path(exe).is_file():
        return None
    r = subprocess.run([exe, "-c", "import OMSimulator"], capture_output=True, env=_clean_env(), timeout=60)
    return Path(exe) if r.returncode == 0 else None


def _clean_env() -> dict:
    # as its users run it: nothing of this project's environment (no PYTHONPATH, no venv)
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}


def run_api(exe: Path, path: Path, result: Path, kind: str, stop: float | None = None,
            step: float | None = None, inputs: dict | None = None, cwd: Path | None = None) -> str:
    """One run in OMSimulator's Python API; its output, or RuntimeError with it."""
    job = {"kind": kind, "path": str(path), "result": str(result), "stop": stop, "step": step, "inputs": inputs or {}}
    r = subprocess.run([str(exe), "-c", _API_SCRIPT, json.dumps(job)], capture_output=True, text=True,
                       env=_clean_env(), cwd=cwd or result.parent, timeout=1800)
    if r.returncode != 0 or not result.is_file():
        raise RuntimeError(f"OMSimulator's Python API exited {r.returncode}: {_last_line(r)}")
    return r.stdout + r.stderr


def run_cli(exe: Path, path: Path, result: Path, stop: float, cwd: Path | None = None) -> str:
    """``OMSimulator FILE --stopTime=T --resultFile=...`` in an empty environment (``env -i``)."""
    r = subprocess.run([str(exe), str(path), f"--stopTime={stop:g}", f"--resultFile={result}"],
                       capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"}, cwd=cwd or result.parent,
                       timeout=1800)
    if r.returncode != 0 or not result.is_file():
        raise RuntimeError(f"OMSimulator exited {r.returncode}: {_last_line(r)}")
    return r.stdout + r.stderr


def _last_line(r) -> str:
    lines = [line for line in (r.stdout + r.stderr).splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("error") or "Error" in line]
    return (errors or lines or ["no output"])[-1][:300]


def read_result(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """OMSimulator's CSV result: (time, {signal: values}), the last row of each time, the signal
    names without the model and system prefixes OMSimulator adds (``plant.psi``, ``psi``)."""
    import pandas as pd
    frame = pd.read_csv(path, skipinitialspace=True)
    frame = frame.groupby("time", sort=True).last().reset_index()
    signals = {}
    for column in frame.columns[1:]:
        parts = column.split(".")
        signals[".".join(parts[-2:]) if len(parts) > 2 else parts[-1]] = frame[column].to_numpy(dtype=float)
    return frame["time"].to_numpy(dtype=float), signals


def available() -> str:
    """Why OMSimulator cannot be used here, or "" when both ways are there."""
    missing = [what for what, found in (("the OMSimulator command line (OMSIMULATOR_HOME or PATH)", command_line()),
                                        ("its Python interpreter (OMSIMULATOR_PYTHON)", python())) if not found]
    return "; ".join(missing)


if __name__ == "__main__":  # a quick look: python -m orchestrator.export.omsimulator
    print(available() or f"OMSimulator: {command_line()}, Python API in {python()}", file=sys.stderr)
