"""Where a step's time goes: each FMU's doStep by Python function, and the FMI layer around it.

    python benchmarks/profile_step.py [--stop 80] [--top 12]
    python benchmarks/profile_step.py --instructions [--tree DIR ...]

Default: scenario 3 through the public API (no log), profiled with cProfile (every Python function
of the FMUs' models and of the master, sorted by their own time), then per FMU, in one process,
the cost of one doStep through FMI (fmpy's ctypes function) against the same step of the slave
object called from Python, and against a ctypes call that does nothing (fmi2GetRealStatus): what
the FMI layer adds to each step (a difference of three timings: on a noisy machine, a rough one).

--instructions: the instructions a step costs (valgrind's callgrind, the difference of a 1 s and an
11 s run, divided by the 1000 extra steps, with a fixed hash seed), for this tree or each --tree given: a figure the noise
of a shared machine does not move, for comparing two versions of the code. About a minute a tree.
Prints tables; it is not a test.
"""
from __future__ import annotations

import argparse
import cProfile
import ctypes
import io
import os
import pstats
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENARIO3 = ROOT / "ssp" / "scenario3.json"
NAMES = {"reference": "Reference", "controller": "SMC", "allocator": "Allocator", "plant": "Plant"}


def profile_run(stop: float, top: int) -> str:
    import orchestrator
    system = orchestrator.check(orchestrator.load(SCENARIO3).with_experiment(stop=stop))
    orchestrator.simulate(system, record=None)  # imports and first instantiation out of the way
    profiler = cProfile.Profile()
    profiler.enable()
    result = orchestrator.simulate(system, record=None)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(top)
    steps = result.steps
    return f"cProfile of {steps} steps (times inflated by the profiler; compare the shares):\n" + \
        "\n".join(line for line in out.getvalue().splitlines() if line.strip())


def _best(fn, *args, n: int = 20000, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(n):
            fn(*args)
        best = min(best, (time.perf_counter() - t) / n)
    return best * 1e6


def fmi_layer() -> list[tuple[str, float, float, float]]:
    """Per FMU: (name, empty ctypes call, doStep through FMI, the slave's do_step from Python), us."""
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    from components.registry import fmu_class
    from orchestrator.master.slave import unpacked
    rows = []
    for component, name in NAMES.items():
        path = ROOT / "fmus" / f"{name}.fmu"
        md = read_model_description(str(path))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unpacked(path), modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=component)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        raw, c = fmu._functions, fmu.component
        status = ctypes.c_double()
        empty = _best(raw["fmi2GetRealStatus"], c, 2, ctypes.byref(status))
        through_fmi = _best(raw["fmi2DoStep"], c, 0.0, 0.01, 1)
        fmu.terminate()
        fmu.freeInstance()
        slave = fmu_class(name)(instance_name=component, resources=str(ROOT), visible=False)
        slave.fmi_value_layout()  # as the native layer does: the step then returns its values
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        python = _best(slave.do_step, 0.0, 0.01)
        rows.append((name, empty, through_fmi, python))
    return rows


def instructions(tree: Path, models: bool = False) -> int:
    """Instructions a step (callgrind), of the API loop on scenario 3 in ``tree``; ``models``: of
    the same loop over the plain model classes, no FMI (bench.py's variant e)."""
    def count(stop: float) -> int:
        if models:
            code = (f"import sys; sys.path[:0] = [{str(tree)!r}, {str(tree / 'benchmarks')!r}]\n"
                    f"import bench\nbench.variant_models({stop})")
        else:
            code = (f"import sys; sys.path.insert(0, {str(tree)!r})\nimport orchestrator\n"
                    f"r = orchestrator.simulate({str(tree / 'ssp' / 'scenario3.json')!r}, stop_time={stop}, record=None)\n"
                    f"assert r.completed, r.reason")
        # a fixed hash seed: with a random one, dict layouts and so the set-up's count vary by
        # tens of millions of instructions from run to run, more than the steps' difference
        r = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-c", code],
                           capture_output=True, text=True, cwd=tree, timeout=3600,
                           env={**os.environ, "PYTHONHASHSEED": "0"})
        found = re.search(r"Collected : (\d+)", r.stderr)
        if r.returncode != 0 or not found:
            raise SystemExit(f"callgrind failed in {tree}: {r.stderr[-800:]}")
        return int(found.group(1))
    return round((count(11.0) - count(1.0)) / 1000)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stop", type=float, default=80.0, help="simulated seconds of the profiled run (default 80)")
    p.add_argument("--top", type=int, default=15, help="functions shown (default 15)")
    p.add_argument("--instructions", action="store_true", help="instructions a step, by callgrind")
    p.add_argument("--tree", type=Path, action="append", help="with --instructions: a checkout (default this one)")
    args = p.parse_args(argv)
    if args.instructions:
        if shutil.which("valgrind") is None:
            raise SystemExit("--instructions needs valgrind on the PATH")
        print("| tree | instructions a step | the models alone (no FMI) | the rest: FMI layer and master |")
        print("| --- | ---: | ---: | ---: |")
        for tree in args.tree or [ROOT]:
            whole, models = instructions(tree.resolve()), instructions(tree.resolve(), models=True)
            print(f"| {tree} | {whole:,} | {models:,} | {whole - models:,} ({(whole - models) / whole:.0%}) |")
        return 0
    import orchestrator
    orchestrator.check(orchestrator.load(SCENARIO3))  # builds the FMUs if needed
    print(profile_run(args.stop, args.top))
    print("\nThe FMI layer, per doStep (best of 3 x 20,000 calls, us):\n")
    print("| FMU | empty ctypes call | doStep through FMI | the slave's do_step in Python | the layer adds |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, empty, through_fmi, python in fmi_layer():
        print(f"| {name} | {empty:.2f} | {through_fmi:.2f} | {python:.2f} | {through_fmi - empty - python:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
