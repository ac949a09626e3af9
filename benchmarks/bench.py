"""Benchmark of the co-simulation master: scenario3 stretched to 400 s (40,000 steps).

    python benchmarks/bench.py [--stop 400] [--repeat 5]

Five ways of running the same FMUs and connections, each in a fresh process, alternating, the
median of ``--repeat`` repetitions; only the stepping loop is timed (instantiation and imports
are not, the same for every variant):

  (a) the orchestrator with full MCAP logging        (b) the orchestrator, logging off
  (c) a minimal hand-written fmpy loop, no logging   (d) libcosim running the exported SSP
  (e) the model classes called from Python, no FMI  (f) (b) with every FMU out of process
  (g) (a) with --live, the Foxglove server up and no client connected

Then a breakdown of (a) per phase, the QP solve-time distribution, the MCAP write rate and the
peak memory of 80 s and 400 s runs. Prints a table; it is not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from importlib.metadata import version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENARIO3 = ROOT / "ssp" / "scenario3.json"
VARIANTS = ("a", "b", "c", "d", "e", "f", "g")
LABELS = {"a": "(a) orchestrator, full MCAP log", "b": "(b) orchestrator, no log",
          "c": "(c) minimal fmpy loop", "d": "(d) libcosim, exported SSP", "e": "(e) models, no FMI",
          "f": "(f) as (b), every FMU out of process", "g": "(g) as (a), with --live, no client"}
# (f): the same run with FMU_OUT_OF_PROCESS=1, each FMU's model in a process of its own (docs/interop.md)
ENVIRONMENTS = {"f": {"FMU_OUT_OF_PROCESS": "1"}}


# --- the variants, each run in its own process (--one) ------------------------------------------
def load(stop: float):
    import orchestrator
    return orchestrator.check(orchestrator.load(SCENARIO3).with_experiment(stop=stop))


def variant_orchestrator(stop: float, log: bool, out: Path, live: bool = False) -> dict:
    """The loop through the public API, plus for (a) the wait at the end until the writer has
    finished the file; (g) the same with the live server (port 0: any free one)."""
    import orchestrator
    writers = []
    if log and not live:
        from orchestrator.records.mcap_logger import McapLogger
        writers.append(McapLogger(out))
    result = orchestrator.simulate(load(stop), record=None, observers=writers, output=out if live else None,
                                   live="127.0.0.1:0" if live else None)
    assert result.completed, result.reason
    report = writers[0].writer_report if writers else {}
    return {"loop_s": result.timings["loop"] + (result.timings["finish"] if log else 0.0),
            "finish_s": result.timings["finish"], "steps": result.steps, "messages": result.messages,
            "writer_busy_s": report.get("busy_s", 0.0), "writer_peak_rss_mb": report.get("peak_rss_mb", 0.0)}


def variant_fmpy_loop(stop: float) -> dict:
    """The floor of the FMI calls: one setReal, one doStep, one getReal of the connected outputs
    per FMU and step, on arrays made once, Gauss-Seidel in the orchestrator's order."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference
    system = load(stop)
    mds = system.descriptions
    tmp = tempfile.mkdtemp()
    fmus = {}
    for comp in system.components:
        md = mds[comp.name]
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(comp.fmu), os.path.join(tmp, comp.name)),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=comp.name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        for k, v in comp.parameters.items():
            (fmu.setString if isinstance(v, str) else fmu.setReal)([vr[k]], [v])
        fmus[comp.name] = (fmu, vr)
    order = ["reference", "controller", "allocator", "plant"]
    plan = {}
    for name in order:
        fmu, vr = fmus[name]
        outs = [c.start.variable for c in system.connections if c.start.component == name]
        outs = list(dict.fromkeys(outs))
        ins = [c for c in system.connections if c.end.component == name]
        plan[name] = {"out_names": outs, "out_vr": (fmi2ValueReference * len(outs))(*[vr[o] for o in outs]),
                      "out": (fmi2Real * len(outs))(), "ins": ins,
                      "in_vr": (fmi2ValueReference * len(ins))(*[vr[c.end.variable] for c in ins]),
                      "in": (fmi2Real * len(ins))()}
    for name in order:
        fmus[name][0].enterInitializationMode()
    for name in order:
        fmus[name][0].exitInitializationMode()
    index = {name: {o: i for i, o in enumerate(plan[name]["out_names"])} for name in order}
    for name in order:
        p = plan[name]
        fmus[name][0].fmi2GetReal(fmus[name][0].component, p["out_vr"], len(p["out"]), p["out"])
    seq = []
    for name in order:
        fmu = fmus[name][0]
        p = plan[name]
        copies = [(plan[c.start.component]["out"], index[c.start.component][c.start.variable], j)
                  for j, c in enumerate(p["ins"])]
        f = fmu._functions
        seq.append((fmu.component, f["fmi2SetReal"], f["fmi2DoStep"], f["fmi2GetReal"], p["in_vr"], p["in"],
                    len(p["in"]), p["out_vr"], p["out"], len(p["out"]), copies))
    n, h = system.steps, system.step
    t0 = time.perf_counter()
    for k in range(n):
        t = k * h
        for comp, set_real, do_step, get_real, in_vr, in_v, n_in, out_vr, out_v, n_out, copies in seq:
            for src, i, j in copies:
                in_v[j] = src[i]
            if n_in:
                set_real(comp, in_vr, n_in, in_v)
            if do_step(comp, t, h, 1) > 1:
                raise RuntimeError("doStep failed")
            if n_out:
                get_real(comp, out_vr, n_out, out_v)
    loop = time.perf_counter() - t0
    return {"loop_s": loop, "steps": n}


def variant_libcosim(stop: float, ssp: Path) -> dict:
    from orchestrator.export.interop import in_subprocess
    _, report = in_subprocess(["system", str(ssp), "--stop", str(stop), "--step", "0.01"],
                              Path(tempfile.mkdtemp()) / "out.npz", timeout=3600)
    return {"loop_s": report["wall_s"], "steps": int(round(stop / 0.01))}


def variant_models(stop: float, qp_times: list | None = None, allocate_times: list | None = None,
                   lag_compensation: bool = False) -> dict:
    """The same loop over the plain models: what Python spends on the physics and control."""
    from components.models.allocation import AllocatorParameters, QPAllocator
    from components.models.plant import PlantParameters, YawPlant
    from components.models.reference import ReferenceGenerator, ReferenceParameters
    from components.models.smc import SlidingModeController
    ref = ReferenceGenerator(ReferenceParameters(heading_table_deg="0 30; 30 -60"))
    plant = YawPlant(PlantParameters())
    smc, alloc = SlidingModeController(), QPAllocator(AllocatorParameters(lag_compensation=lag_compensation))
    if qp_times is not None:
        solve = alloc.solve_qp

        def timed_solve(*args):
            t = time.perf_counter()
            out = solve(*args)
            qp_times.append(time.perf_counter() - t)
            return out
        alloc.solve_qp = timed_solve
    psi_d, rate_d, acc_d, U_cmd = ref.at(0.0)
    h, n = 0.01, int(round(stop / 0.01))
    psi, r, U = plant.x[0], plant.x[1], plant.x[2]
    t0 = time.perf_counter()
    for k in range(n):
        t = k * h
        psi_d, rate_d, acc_d, U_cmd = ref.step(t, h)
        tau = smc.compute(psi, r, U, psi_d, rate_d, acc_d).tau_c
        if allocate_times is None:
            a = alloc.allocate(tau, U, h)
        else:
            started = time.perf_counter()
            a = alloc.allocate(tau, U, h)
            allocate_times.append(time.perf_counter() - started)
        plant.step(t, h, a.delta_cmd, a.u_bow_cmd, U_cmd)
        psi, r, U = plant.x[0], plant.x[1], plant.x[2]
    return {"loop_s": time.perf_counter() - t0, "steps": n}


def api_loop(calls: int = 1000, stop: float = 0.5) -> dict:
    """``calls`` simulate calls of a short run in one process: memory and time per call."""
    import orchestrator
    system = load(stop)
    rss, per_call = [], []
    for i in range(calls):
        t = time.perf_counter()
        result = orchestrator.simulate(system, record=["plant.psi"])
        per_call.append(time.perf_counter() - t)
        assert result.completed, result.reason
        if i % 100 == 99:
            rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return {"calls": calls, "rss_mb": rss, "first_100_ms": statistics.mean(per_call[:100]) * 1e3,
            "last_100_ms": statistics.mean(per_call[-100:]) * 1e3}


def breakdown(stop: float, out: Path) -> dict:
    """Variant (a) with every phase timed (the timers themselves cost a little). The timers are
    Python wrappers around the FMI functions, so this run takes the Python stepping loop, not the
    C one (orchestrator/master/stepper.py uses C only where every function is a C function)."""
    from orchestrator.master.algorithm import ComponentStep
    from orchestrator.master.slave import Read
    from orchestrator.records.mcap_logger import McapLogger
    acc = defaultdict(float)

    def timed(key, fn):
        def wrapper(*args):
            t = time.perf_counter()
            result = fn(*args)
            acc[key] += time.perf_counter() - t
            return result
        return wrapper

    made = ComponentStep.__post_init__

    def timed_component(self):
        made(self)
        self.set_real = timed("fmi2SetReal", self.set_real)
        self.do_step = timed(f"fmi2DoStep {self.name}", self.do_step)
        self.reads = [Read(timed("fmi2Get* (every variable)", r.function), r.refs, r.count, r.values, r.fmi_name)
                      for r in self.reads]
    ComponentStep.__post_init__ = timed_component
    McapLogger.stepped = timed("log: values into the writer's pipe", McapLogger.stepped)
    r = variant_orchestrator(stop, True, out)
    phases = dict(acc)
    phases["log: waiting at the end for the writer"] = r["finish_s"]
    phases["master bookkeeping (copies, loop)"] = r["loop_s"] - sum(phases.values())
    return {"loop_s": r["loop_s"], "phases": phases, "messages": r["messages"], "writer_busy_s": r["writer_busy_s"]}


def one(args) -> None:
    out = Path(tempfile.mkdtemp()) / "bench.mcap"
    if args.one == "a":
        r = variant_orchestrator(args.stop, True, out)
    elif args.one == "g":
        r = variant_orchestrator(args.stop, True, out, live=True)
    elif args.one in ("b", "f"):  # f: the environment of child() makes it out of process
        r = variant_orchestrator(args.stop, False, out)
    elif args.one == "c":
        r = variant_fmpy_loop(args.stop)
    elif args.one == "d":
        r = variant_libcosim(args.stop, Path(args.ssp))
    elif args.one == "e":
        r = variant_models(args.stop)
    elif args.one == "breakdown":
        r = breakdown(args.stop, out)
    elif args.one == "qp":
        times: list[float] = []
        r = variant_models(args.stop, times)
        times.sort()
        r["qp_median_us"] = times[len(times) // 2] * 1e6
        r["qp_p99_us"] = times[int(len(times) * 0.99)] * 1e6
        r["qp_max_us"] = times[-1] * 1e6
    elif args.one in ("allocate", "allocate-lc"):  # the whole allocate(): the paper's, or lag-compensated
        times = []
        r = variant_models(args.stop, allocate_times=times, lag_compensation=args.one == "allocate-lc")
        r["allocate_median_us"] = statistics.median(times) * 1e6
    elif args.one == "apiloop":
        r = api_loop()
    elif args.one == "memory":
        r = variant_orchestrator(args.stop, True, out)
    r["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(r))
    sys.stdout.flush()


def child(variant: str, stop: float, ssp: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "FMU_OUT_OF_PROCESS"}
    r = subprocess.run([sys.executable, __file__, "--one", variant, "--stop", str(stop), "--ssp", str(ssp)],
                       capture_output=True, text=True, cwd=ROOT, timeout=3600, env={**env, **ENVIRONMENTS.get(variant, {})})
    if r.returncode != 0:
        raise SystemExit(f"variant {variant} failed: {r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stop", type=float, default=400.0)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--one", choices=VARIANTS + ("breakdown", "qp", "allocate", "allocate-lc", "memory", "apiloop"),
                   help=argparse.SUPPRESS)
    p.add_argument("--ssp", default="", help=argparse.SUPPRESS)
    p.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = p.parse_args()
    if args.one:
        one(args)
        return 0

    import build_fmus
    from orchestrator.cli import main as orchestrator
    build_fmus.build(ROOT / "fmus", quiet=True)
    ssp = Path(tempfile.mkdtemp()) / "scenario3.ssp"
    with open(os.devnull, "w") as devnull:
        old, sys.stdout = sys.stdout, devnull
        try:
            assert orchestrator(["export-ssp", str(SCENARIO3), "-o", str(ssp)]) == 0
        finally:
            sys.stdout = old
    steps = int(round(args.stop / 0.01))
    print(f"scenario3 for {args.stop:g} s ({steps} steps of 0.01 s); {args.repeat} repetitions, alternating, "
          f"median; each variant in a fresh process", flush=True)
    samples = defaultdict(list)
    for rep in range(args.repeat):
        for v in VARIANTS:
            samples[v].append(child(v, args.stop, ssp)["loop_s"])
        print(f"  repetition {rep + 1}: " + "  ".join(f"{v}={samples[v][-1]:.2f}s" for v in VARIANTS), flush=True)
    med = {v: statistics.median(samples[v]) for v in VARIANTS}

    print()
    print("| variant | loop (s), median | steps/s | µs/step | spread (min-max, s) |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for v in VARIANTS:
        print(f"| {LABELS[v]} | {med[v]:.3f} | {steps / med[v]:,.0f} | {med[v] / steps * 1e6:.1f} | "
              f"{min(samples[v]):.2f}-{max(samples[v]):.2f} |")
    ratios = {"a/c": med["a"] / med["c"], "b/c": med["b"] / med["c"], "d/a": med["d"] / med["a"],
              "a/e": med["a"] / med["e"], "c/e": med["c"] / med["e"], "f/b": med["f"] / med["b"],
              "g/a": med["g"] / med["a"]}
    # d/a and a/e: issue 21's targets (the master and its log near the models' own cost)
    # g/a: issue 32's (--live with no client costs at most 10 % over the same run without it)
    targets = {"a/c": ("<=", 1.5), "b/c": ("<=", 1.15), "d/a": (">=", 3.0), "a/e": ("<=", 2.0), "c/e": None,
               "f/b": None, "g/a": ("<=", 1.10)}
    print()
    print("| ratio | value | target | met |")
    print("| --- | ---: | --- | --- |")
    for k, v in ratios.items():
        t = targets[k]
        met = "–" if t is None else ("yes" if (v <= t[1] if t[0] == "<=" else v >= t[1]) else "**no**")
        print(f"| {k} | {v:.2f} | {'' if t is None else f'{t[0]} {t[1]}'} | {met} |")
    # issue 28's target: out of process costs at most 10 µs more per FMU step (four FMUs a step)
    extra = (med["f"] - med["b"]) / (steps * 4) * 1e6
    print(f"\nout of process: {extra:.1f} µs more per FMU step than in process ((f - b) / (4 x {steps}); "
          f"target <= 10 µs: {'met' if extra <= 10 else '**not met**'})")

    bd = child("breakdown", args.stop, ssp)
    print()
    print(f"Breakdown of (a), instrumented run ({bd['loop_s']:.2f} s with the timers, on the Python stepping "
          f"loop: the timers are Python wrappers); the JSON encoding and MCAP writing run in the writer process, "
          f"beside the loop:")
    print("| phase | s | share | µs/step |")
    print("| --- | ---: | ---: | ---: |")
    for k, v in sorted(bd["phases"].items(), key=lambda kv: -kv[1]):
        print(f"| {k} | {v:.3f} | {v / bd['loop_s']:.0%} | {v / steps * 1e6:.1f} |")
    rate = bd["messages"] / bd["writer_busy_s"]
    print(f"\nMCAP log: the writer process encoded and wrote {bd['messages']} messages in {bd['writer_busy_s']:.2f} s "
          f"of its own time: {rate:,.0f} messages/s")

    qp = child("qp", args.stop, ssp)
    print(f"QP solve (piqp update + solve, {steps} solves): median {qp['qp_median_us']:.1f} µs, "
          f"p99 {qp['qp_p99_us']:.1f} µs, max {qp['qp_max_us']:.1f} µs (target: median <= 20 µs: "
          f"{'met' if qp['qp_median_us'] <= 20 else 'NOT met'})")
    paper, compensated = (statistics.median(child(v, args.stop, ssp)["allocate_median_us"] for _ in range(3))
                          for v in ("allocate", "allocate-lc"))
    print(f"allocate() per call, the whole step (median of 3 runs' medians): the paper's allocator "
          f"{paper:.1f} µs, lag-compensated {compensated:.1f} µs ({compensated / paper:.2f} x)")
    short, long_ = child("memory", 80.0, ssp), child("memory", args.stop, ssp)
    growth = long_["peak_rss_mb"] - short["peak_rss_mb"]
    writer_growth = long_["writer_peak_rss_mb"] - short["writer_peak_rss_mb"]
    print(f"Peak RSS of (a), master: {short['peak_rss_mb']:.1f} MB for 80 s, {long_['peak_rss_mb']:.1f} MB for "
          f"{args.stop:g} s: {growth:+.1f} MB; log writer: {short['writer_peak_rss_mb']:.1f} MB, "
          f"{long_['writer_peak_rss_mb']:.1f} MB: {writer_growth:+.1f} MB (target: within 20 MB: "
          f"{'met' if abs(growth) <= 20 and abs(writer_growth) <= 20 else 'NOT met'})")
    loop = child("apiloop", args.stop, ssp)
    print(f"API loop: {loop['calls']} orchestrator.simulate calls of a 0.5 s scenario3 in one process: peak RSS "
          f"{loop['rss_mb'][0]:.1f} MB after 100, {loop['rss_mb'][-1]:.1f} MB after {loop['calls']} "
          f"({(loop['rss_mb'][-1] - loop['rss_mb'][0]) / (loop['calls'] - 100) * 1024:.1f} kB per call); "
          f"{loop['first_100_ms']:.1f} ms per call over the first 100, {loop['last_100_ms']:.1f} ms over the "
          f"last 100 (ratio {loop['last_100_ms'] / loop['first_100_ms']:.2f})")
    print(f"\nMachine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, Python "
          f"{platform.python_version()}; " + ", ".join(f"{p} {version(p)}" for p in
                                                      ("fmpy", "pythonfmu", "piqp", "mcap", "numpy", "libcosimpy")))
    if args.json:
        args.json.write_text(json.dumps({"median_s": med, "samples": samples, "ratios": ratios, "breakdown": bd,
                                         "qp": qp, "memory": {"short": short, "long": long_}, "api_loop": loop}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
