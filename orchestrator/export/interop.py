"""Run the FMUs and exported systems in libcosim (DNV's Open Simulation Platform, via libcosimpy).

Each run goes in a child process (``python -m orchestrator.export.interop ...``): libcosim loads the
pythonfmu FMUs into its own process, and one process that ran many executions crashed at exit
now and then (ecosystem.md). The child writes the sampled series to an ``.npz`` file and prints
its timing as JSON.

    python -m orchestrator.export.interop system SYSTEM.ssp --stop 80 --step 0.01 --var plant.psi -o out.npz
    python -m orchestrator.export.interop fmu Plant.fmu --stop 1 --step 0.01 -o out.npz
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _names(execution, index) -> dict[str, int]:
    return {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
            for v in execution.slave_variables(index)}


def _sample(observer, series, steps):
    out = {}
    for key, (index, ref) in series.items():
        times, _, values = observer.time_series_real_samples(index, ref, 0, steps + 1)
        out[key] = np.asarray(values, float)
        out["t"] = np.asarray(times, float) / 1e9
    return out


def run_system(ssp: Path, stop: float, step: float, variables: list[str]) -> tuple[dict, float]:
    """Load an .ssp in libcosim, simulate to ``stop``; return the series and the wall time."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    try:
        execution = CosimExecution.from_ssp_file(str(ssp))
    except AssertionError:
        from libcosimpy._internal import get_last_error_message
        raise RuntimeError(f"libcosim could not load {ssp}: {get_last_error_message()}") from None
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer)
    series = {}
    for key in variables:
        comp, var = key.split(".", 1)
        index = execution.slave_index_from_instance_name(comp)
        series[key] = (index, _names(execution, index)[var])
        observer.start_time_series(index, series[key][1], CosimVariableType.REAL)
    t1 = time.perf_counter()
    if not execution.simulate_until(int(round(stop * 1e9))):
        from libcosimpy._internal import get_last_error_message
        raise RuntimeError(f"libcosim simulation failed: {get_last_error_message()}")
    wall = time.perf_counter() - t1  # the stepping alone, as for the other masters
    return _sample(observer, series, int(round(stop / step))), wall


def run_fmu(fmu: Path, stop: float, step: float) -> tuple[dict, float]:
    """One FMU alone in a libcosim execution; every Real output sampled."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(int(round(step * 1e9)))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name=fmu.stem))
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer)
    series = {}
    for v in execution.slave_variables(index):
        if v.causality == CosimVariableCausality.OUTPUT.value and v.type == CosimVariableType.REAL.value:
            name = v.name.decode() if isinstance(v.name, bytes) else v.name
            series[name] = (index, v.reference)
            observer.start_time_series(index, v.reference, CosimVariableType.REAL)
    t0 = time.perf_counter()
    if not execution.simulate_until(int(round(stop * 1e9))):
        from libcosimpy._internal import get_last_error_message
        raise RuntimeError(f"libcosim simulation of {fmu.name} failed: {get_last_error_message()}")
    return _sample(observer, series, int(round(stop / step))), time.perf_counter() - t0


def in_subprocess(args: list[str], out: Path, timeout: float = 600) -> tuple[dict, dict]:
    """Run this module in a child process; return the series and its report."""
    r = subprocess.run([sys.executable, "-m", "orchestrator.export.interop", *args, "-o", str(out)],
                       capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0:
        raise RuntimeError(f"libcosim run failed ({r.returncode}): {r.stderr.strip()[-3000:]}")
    report = json.loads(r.stdout.strip().splitlines()[-1])
    with np.load(out) as data:
        return {k: data[k] for k in data.files}, report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m orchestrator.export.interop")
    sub = p.add_subparsers(dest="what", required=True)
    s = sub.add_parser("system")
    s.add_argument("file", type=Path)
    s.add_argument("--stop", type=float, required=True)
    s.add_argument("--step", type=float, required=True)
    s.add_argument("--var", action="append", default=[])
    s.add_argument("-o", "--output", type=Path, required=True)
    f = sub.add_parser("fmu")
    f.add_argument("file", type=Path)
    f.add_argument("--stop", type=float, default=1.0)
    f.add_argument("--step", type=float, default=0.01)
    f.add_argument("-o", "--output", type=Path, required=True)
    args = p.parse_args(argv)
    if args.what == "system":
        data, wall = run_system(args.file, args.stop, args.step, args.var)
    else:
        data, wall = run_fmu(args.file, args.stop, args.step)
    np.savez(args.output, **data)
    from importlib.metadata import version
    print(json.dumps({"wall_s": wall, "samples": int(len(data.get("t", []))), "libcosimpy": version("libcosimpy")}))
    return 0


if __name__ == "__main__":
    from ..lifecycle import leave
    # libcosim's destructors can abort at teardown as pythonfmu's do (lifecycle.py).
    leave(main())
