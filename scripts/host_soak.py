"""Process-exit soak: many short processes that load the FMUs, each ending normally; counts exit codes.

    python scripts/host_soak.py [--runs 2000] [--jobs 2]

Four kinds of process, in turn:
  c-host    tests/native/fmi_host.c under `env -i`, each FMU for 1000 steps (a host that is not Python)
  refused   the same host with a parameter the FMU refuses, 10 refused instantiations per process
  fmpy      a user's script: fmpy.simulate_fmu of one FMU, then a normal interpreter exit
  api       a user's script: orchestrator.simulate of scenario 3 (2 s), then a normal exit
Prints the counts of exit codes per kind; any code but 0 is a failure (134: abort, 139: segfault).
"""
from __future__ import annotations

import argparse
import collections
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=2000)
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    import fmpy
    import build_fmus
    from fmpy import extract
    from test_c_host import CASES, host_args, real_outputs

    build_fmus.build(ROOT / "fmus", quiet=True)
    work = Path(tempfile.mkdtemp(prefix="soak_"))
    host = work / "fmi_host"
    subprocess.run([shutil.which("cc") or "gcc", "-O1", "-Wall", f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                    str(ROOT / "tests" / "native" / "fmi_host.c"), "-o", str(host), "-ldl"], check=True)
    folders = {n: Path(extract(str(ROOT / "fmus" / f"{n}.fmu"), str(work / n))) for n in CASES}
    names = list(CASES)
    jobs = []
    for i in range(args.runs):
        kind = ("c-host", "refused", "fmpy", "api")[i % 4]
        name = names[(i // 4) % len(names)]
        inputs, (parameter, bad) = CASES[name]
        if kind == "c-host":
            cmd = [str(host), *host_args(name, folders[name], inputs, real_outputs(name))]
            env = {}
        elif kind == "refused":
            cmd = [str(host), *host_args(name, folders[name], {**inputs, parameter: bad}, [], ["--refused", "--repeat", "10"])]
            env = {}
        elif kind == "fmpy":
            cmd = [sys.executable, "-c", f"from fmpy import simulate_fmu; r = simulate_fmu({str(ROOT / 'fmus' / (name + '.fmu'))!r}, "
                                         f"stop_time=2.0, step_size=0.01, start_values={inputs!r}); print(len(r))"]
            env = None
        else:
            cmd = [sys.executable, "-c", f"import orchestrator; r = orchestrator.simulate({str(ROOT / 'ssp' / 'scenario3.json')!r}, "
                                         f"stop_time=2.0, record=['plant.psi'], build=False); assert r.completed, r.reason"]
            env = None
        jobs.append((kind, cmd, env))

    def run(job):
        kind, cmd, env = job
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT, timeout=600)
        return kind, r.returncode, r.stderr[-500:] if r.returncode else ""

    counts = collections.defaultdict(collections.Counter)
    failures = []
    with ThreadPoolExecutor(args.jobs) as pool:
        for k, (kind, code, err) in enumerate(pool.map(run, jobs)):
            counts[kind][code] += 1
            if code:
                failures.append((kind, code, err))
            if (k + 1) % 200 == 0:
                print(f"  {k + 1} processes", flush=True)
    total = sum(sum(c.values()) for c in counts.values())
    print(f"{total} processes:")
    for kind, c in counts.items():
        print(f"  {kind:<8} " + ", ".join(f"exit {code}: {n}" for code, n in sorted(c.items())))
    for kind, code, err in failures[:10]:
        print(f"  FAILED {kind} exit {code}: {err}")
    shutil.rmtree(work, ignore_errors=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
