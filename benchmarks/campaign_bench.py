"""Benchmark of campaigns: 200 cases of scenario 3 (80 s each), metrics only, no logs.

    python benchmarks/campaign_bench.py [--cases 200] [--memory-cases 2000] [--only-campaigns]

Three ways of running the same cases, one after the other in this run (compare the ratios):
  (1) the campaign on a LocalCluster with 1 worker
  (2) the campaign on a LocalCluster with 2 workers
  (3) what a user would write without campaigns: a process pool of 2 running
      `python -m orchestrator run --set ...` per case and reading the metrics back from the log
Then the per-case breakdown (in the worker: the stepping loop against the rest), the cost of
shipping the FMUs to the workers as bytes (the FmuStore plugin's registration, as a share of the
campaign's wall time), and the memory of the client and the workers over --memory-cases short
cases (--only-campaigns: (1) and (2) and the shipping, nothing else). Prints a table; it is not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENARIO3 = ROOT / "ssp" / "scenario3.json"
METRICS = [
    {"name": "settle_turn_s", "kind": "settling_time", "signal": "plant.psi", "reference": "reference.psi_d",
     "band": "1 deg", "after": 30.0},
    {"name": "overshoot_turn_pct", "kind": "overshoot", "signal": "plant.psi", "reference": "reference.psi_d",
     "after": 30.0},
    {"name": "iae", "kind": "iae", "signal": "plant.psi", "reference": "reference.psi_d"},
    {"name": "rudder_tv", "kind": "total_variation", "signal": "allocator.delta_cmd", "limit": "30 deg"},
]


def campaign_file(folder: Path, cases: int, stop: float | None = None) -> Path:
    doc = {"name": "bench", "system": str(SCENARIO3),
           "factors": {"lam": {"low": 0.8, "high": 1.2}, "k": {"low": 1.2, "high": 1.6}, "A_d": {"low": 0.0, "high": 2.0}},
           "set": {"controller.lambda": "lam", "controller.K_factor": "k", "plant.A_d": "A_d"},
           "design": {"type": "random", "samples": cases, "seed": 1}, "metrics": METRICS, "keep_logs": "none"}
    if stop is not None:
        doc["stop_time"] = stop
    path = folder / f"bench-{cases}-{stop}.json"
    path.write_text(json.dumps(doc))
    return path


def with_campaign(path: Path, workers: int, out: Path) -> dict:
    from orchestrator import campaigns
    c = campaigns.load(path)
    t = time.perf_counter()
    summary = campaigns.run(c, out, workers=workers, progress=False, announce=lambda text: None)
    wall = time.perf_counter() - t
    rows = campaigns.read_rows(out)
    assert summary["ok"] == len(c.cases), summary
    return {"wall_s": wall, "cases": len(c.cases), "rows": rows, "shipping_s": summary["shipping_s"]}


def _one_subprocess(job) -> dict:
    """A case the way a user would run it: the CLI with --set, then the metrics from the log."""
    index, parameters, tmp = job
    from orchestrator.campaigns.metrics import compute
    from orchestrator.master.result import Result
    from orchestrator.records.logs import read_channels
    import numpy as np
    log = Path(tmp) / f"case{index}.mcap"
    cmd = [sys.executable, "-m", "orchestrator", "run", str(SCENARIO3), "-o", str(log), "-q", "--no-build"]
    for target, value in parameters.items():
        cmd += ["--set", f"{target}={value!r}"]
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    data = read_channels(log, ["/plant", "/reference", "/allocator"])
    signals = {f"{topic[1:]}.{k}": np.asarray(v, float) for topic, cols in data.items() for k, v in cols.items() if k != "t"}
    r = Result(completed=True, steps=0, end_time=0.0, time=np.asarray(data["/plant"]["t"]), signals=signals)
    log.unlink()
    return compute(r, METRICS)


def with_subprocesses(path: Path, workers: int) -> dict:
    from orchestrator import campaigns
    c = campaigns.load(path)
    tmp = tempfile.mkdtemp()
    t = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_one_subprocess, [(k.index, k.parameters, tmp) for k in c.cases]))
    return {"wall_s": time.perf_counter() - t, "cases": len(c.cases), "rows": rows}


def memory(path: Path, workers: int, out: Path) -> dict:
    """RSS of the client and the workers after the first tenth of the cases and at the end."""
    from distributed import Client, LocalCluster
    from orchestrator import campaigns
    from orchestrator.campaigns.metrics import signals
    from orchestrator.campaigns.worker import run_case
    c = campaigns.load(path)

    def rss():
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    client = Client(cluster)
    common = {"system": str(c.system.path), "experiment": [c.system.start, c.system.stop, c.system.step, c.system.algorithm],
              "metrics": c.metrics, "signals": signals(c.metrics),
              "keep_logs": "none", "log_dir": str(out), "timeout_s": 600.0}
    marks = {}
    tenth = len(c.cases) // 10
    for start, stop_ in ((0, tenth), (tenth, len(c.cases))):
        futures = [client.submit(run_case, {**common, "case": {"index": k.index, "key": k.key, "factors": k.factors,
                                                               "parameters": k.parameters}},
                                 key=f"mem-{k.key}", pure=False) for k in c.cases[start:stop_]]
        client.gather(futures)
        del futures
        marks[stop_] = {"client_mb": rss(), "workers_mb": sorted(client.run(rss).values())}
    client.close()
    cluster.close()
    return marks


def stolen_s() -> float:
    """CPU time the hypervisor has taken from this machine since boot, all CPUs (the steal column of
    /proc/stat); NaN where there is none to read. On a shared virtual machine the second core is
    often given only in part: what a ratio of 2 workers to 1 can be depends on it."""
    try:
        return int(Path("/proc/stat").read_text().split("\n", 1)[0].split()[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _plain_chunk(job) -> float:
    """Cases of a campaign run one after the other in this process, with orchestrator.simulate and no
    Dask; the seconds they took (after one warm-up case: imports and the first instantiation)."""
    path, indices = job
    from orchestrator import campaigns
    from orchestrator.api import simulate
    from orchestrator.campaigns.metrics import signals
    c = campaigns.load(path)
    record = signals(c.metrics)
    simulate(c.system.with_parameters(c.cases[0].parameters), record=record)
    t = time.perf_counter()
    for i in indices:
        simulate(c.system.with_parameters(c.cases[i].parameters), record=record)
    return time.perf_counter() - t


def plain_processes(path: Path, cases: int, processes: int) -> float:
    """The machine's own ceiling: the same cases split over ``processes`` plain processes (no
    scheduler, no client), the slowest one's time."""
    chunks = [(path, list(range(k, cases, processes))) for k in range(processes)]
    with ProcessPoolExecutor(max_workers=processes) as pool:
        return max(pool.map(_plain_chunk, chunks))


def short_cases(tmp: Path, cases: int, stop: float, repeat: int) -> int:
    """Short cases, where what is not the loop weighs most: the 2-vs-1 ratio of whole campaigns
    (cluster start included, client and scheduler on the same cores), beside the same cases in plain
    processes and the CPU time the hypervisor took meanwhile, and a case's own parts."""
    import statistics
    path = campaign_file(tmp, cases, stop=stop)
    walls = {1: [], 2: []}
    stolen = {1: [], 2: []}
    plain = {1: [], 2: []}
    rows = None
    for r in range(repeat):
        for workers in (1, 2):
            before = stolen_s()
            got = with_campaign(path, workers, tmp / f"short-{workers}-{r}")
            walls[workers].append(got["wall_s"])
            stolen[workers].append((stolen_s() - before) / (2 * got["wall_s"]))  # share of 2 cores' time
            if workers == 1:
                rows = got["rows"]
        for processes in (1, 2):
            plain[processes].append(plain_processes(path, cases, processes))
    med = {w: statistics.median(v) for w, v in walls.items()}
    best = {w: min(v) for w, v in walls.items()}
    loop = float(rows["loop_s"].median())
    rest = float((rows["wall_s"] - rows["loop_s"]).median())
    ceiling = statistics.median(a / b for a, b in zip(plain[1], plain[2]))
    print(f"{cases} cases of scenario 3 for {stop:g} s ({round(stop / 0.01)} steps each), {os.cpu_count()} cores, "
          f"{repeat} campaigns each, alternating (median; best: the run the machine disturbed least)")
    print()
    print("| | median | best |")
    print("| --- | ---: | ---: |")
    print(f"| campaign, 1 worker (s) | {med[1]:.2f} | {best[1]:.2f} |")
    print(f"| campaign, 2 workers (s) | {med[2]:.2f} | {best[2]:.2f} |")
    print(f"| 2 workers / 1 worker, throughput (target >= 1.7) | {med[1] / med[2]:.2f} | {best[1] / best[2]:.2f} |")
    print(f"| CPU taken by the hypervisor during the 2-worker campaigns (share of 2 cores) | "
          f"{statistics.median(stolen[2]):.0%} | {min(stolen[2]):.0%} |")
    print(f"| the same cases in plain processes, no Dask: 2 / 1 (the machine's ceiling now) | {ceiling:.2f} | "
          f"{min(plain[1]) / min(plain[2]):.2f} |")
    print(f"| a case on 1 worker: its loop (ms, median) | {loop * 1e3:.1f} | |")
    print(f"| a case on 1 worker: the rest in the worker (ms, median) | {rest * 1e3:.1f} | |")
    print("\nper repetition, 1 worker / 2 workers (s), CPU stolen in the 2-worker run, plain 2 / 1:")
    for r in range(repeat):
        print(f"  {walls[1][r]:.2f} / {walls[2][r]:.2f} = {walls[1][r] / walls[2][r]:.2f}, stolen {stolen[2][r]:.0%}, "
              f"plain {plain[1][r] / plain[2][r]:.2f}")
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", type=int, default=200)
    p.add_argument("--memory-cases", type=int, default=2000)
    p.add_argument("--json", type=Path)
    p.add_argument("--only-campaigns", action="store_true", help="(1), (2) and the shipping cost only")
    p.add_argument("--short", type=float, metavar="STOP", help="only short cases: --cases cases of STOP simulated "
                   "seconds, 1 worker and 2 alternating --repeat times (the median), and the per-case overhead")
    p.add_argument("--repeat", type=int, default=3, help="with --short (default 3)")
    args = p.parse_args()
    import build_fmus
    build_fmus.build(ROOT / "fmus", quiet=True)
    tmp = Path(tempfile.mkdtemp())
    if args.short:
        return short_cases(tmp, args.cases, args.short, args.repeat)
    path = campaign_file(tmp, args.cases)
    print(f"{args.cases} cases of scenario 3 (80 s, 8000 steps each), metrics only, no logs; {os.cpu_count()} cores",
          flush=True)
    one = with_campaign(path, 1, tmp / "one")
    print(f"  (1) campaign, 1 worker:  {one['wall_s']:.1f} s", flush=True)
    two = with_campaign(path, 2, tmp / "two")
    print(f"  (2) campaign, 2 workers: {two['wall_s']:.1f} s", flush=True)
    shipping = max(one["shipping_s"] / one["wall_s"], two["shipping_s"] / two["wall_s"])
    print(f"  shipping the FMUs as bytes: {one['shipping_s'] * 1e3:.0f} ms to 1 worker, {two['shipping_s'] * 1e3:.0f} ms "
          f"to 2, at most {shipping:.2%} of a campaign's wall time (target <= 5 %: "
          f"{'met' if shipping <= 0.05 else 'NOT met'})", flush=True)
    if args.only_campaigns:
        print(f"| (2)/(1) throughput | {one['wall_s'] / two['wall_s']:.2f} |")
        return 0
    sub = with_subprocesses(path, 2)
    print(f"  (3) process pool of 2 running the CLI per case: {sub['wall_s']:.1f} s", flush=True)
    same = all(a[m["name"]] == b or abs(a[m["name"]] - b) <= 1e-9 * max(1.0, abs(b)) or (a[m["name"]] != a[m["name"]] and b != b)
               for a, (_, row) in zip(sub["rows"], two["rows"].iterrows()) for m in METRICS for b in [row[m["name"]]])
    rows = two["rows"]
    per_case_in_worker = float((rows["wall_s"] - rows["loop_s"]).mean())
    loop = float(rows["loop_s"].mean())
    whole = 1.0 - float(rows["loop_s"].sum()) / (2 * two["wall_s"])
    ratios = {"(2)/(1) throughput": one["wall_s"] / two["wall_s"], "(2)/(3) throughput": sub["wall_s"] / two["wall_s"]}
    print()
    print("| way | wall (s) | cases/s |")
    print("| --- | ---: | ---: |")
    for label, r in (("(1) campaign, 1 worker", one), ("(2) campaign, 2 workers", two), ("(3) process pool of CLI runs", sub)):
        print(f"| {label} | {r['wall_s']:.1f} | {r['cases'] / r['wall_s']:.2f} |")
    print()
    print("| ratio | value | target | met |")
    print("| --- | ---: | --- | --- |")
    for (k, v), target in zip(ratios.items(), (1.7, 1.5)):
        print(f"| {k} | {v:.2f} | >= {target} | {'yes' if v >= target else '**no**'} |")
    print(f"| overhead per case in the worker (all but the loop) / case wall | {per_case_in_worker / (per_case_in_worker + loop):.1%} | <= 15 % | "
          f"{'yes' if per_case_in_worker / (per_case_in_worker + loop) <= 0.15 else '**no**'} |")
    print(f"| overhead of the whole campaign (2 workers' time not in a loop) | {whole:.1%} | | |")
    print(f"\nPer case (2 workers): stepping loop {loop * 1000:.0f} ms, the rest in the worker "
          f"{per_case_in_worker * 1000:.0f} ms (instantiation, initialization, metrics); the same metrics as the CLI "
          f"runs: {'yes' if same else 'NO'}")
    mem_path = campaign_file(tmp, args.memory_cases, stop=2.0)
    marks = memory(mem_path, 2, tmp / "mem")
    (a, first), (b, last) = sorted(marks.items())
    growth_c = last["client_mb"] - first["client_mb"]
    growth_w = max(l - f for l, f in zip(last["workers_mb"], first["workers_mb"]))
    print(f"Memory over {args.memory_cases} short cases (2 s each): client peak RSS {first['client_mb']:.0f} MB after {a}, "
          f"{last['client_mb']:.0f} MB after {b} ({growth_c:+.1f} MB); workers {first['workers_mb']} MB -> "
          f"{last['workers_mb']} MB (largest growth {growth_w:+.1f} MB); target <= 50 MB: "
          f"{'met' if max(growth_c, growth_w) <= 50 else 'NOT met'}")
    if args.json:
        args.json.write_text(json.dumps({"one_s": one["wall_s"], "two_s": two["wall_s"], "cli_pool_s": sub["wall_s"],
                                         "ratios": ratios, "loop_ms": loop * 1e3, "rest_ms": per_case_in_worker * 1e3,
                                         "memory": marks}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
