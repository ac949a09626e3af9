"""Whole-process cost of scenario 3 stretched to 400 s, this checkout against an earlier commit,
measured in one run, alternating, each in a fresh process (compare the ratios, not the seconds):

    python benchmarks/compare_commits.py [--base 95bd53c] [--repeat 5] [--stop 400]

  run   ``python -m orchestrator run ssp/scenario3.json --stop-time 400 -o RUN.mcap -q``: imports,
        checks, instantiation, 40,000 steps and the full MCAP log, until the process exits
  api   ``orchestrator.simulate("ssp/scenario3.json", stop_time=400, record=None)`` in a fresh
        interpreter: the same without the log

  case  with ``--cases N``: the study's Monte Carlo campaign (ssp/campaigns/uncertainty-smc-ca.json,
        scenario 3 for 80 s with the plant's constants and the disturbance drawn) on N random cases,
        ``python -m orchestrator campaign run`` with 1 worker: the median of the cases' own wall time
        (``wall_s`` in each row: the system's parameters, instantiation, the loop, the metrics)

The base commit is checked out into a temporary git worktree and its FMUs are built there with
its own build_fmus.py; both run on this venv's packages (PYTHONPATH puts each tree first).
Prints a table; it is not a test.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _env(tree: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(tree)
    return env


def _timed(cmd: list[str], tree: Path) -> float:
    t = time.perf_counter()
    r = subprocess.run(cmd, cwd=tree, env=_env(tree), capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} in {tree} -> {r.returncode}: {r.stderr[-600:]}")
    return wall


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--base", default="95bd53c", help="the commit to compare with (default 95bd53c)")
    p.add_argument("--repeat", type=int, default=5, help="runs of each kind in each tree (default 5)")
    p.add_argument("--stop", type=float, default=400.0, help="simulated seconds (default 400)")
    p.add_argument("--cases", type=int, default=0, help="also a campaign of this many study cases a tree "
                                                        "and repetition, per case (default 0: not run)")
    args = p.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="compare_commits_"))
    base = work / "base"
    subprocess.run(["git", "worktree", "add", "--detach", str(base), args.base], cwd=ROOT, check=True,
                   capture_output=True)
    try:
        for tree in (base, ROOT):
            subprocess.run([sys.executable, "build_fmus.py"], cwd=tree, env=_env(tree), check=True,
                           capture_output=True)
        out = work / "run.mcap"
        kinds = {
            "run": [sys.executable, "-m", "orchestrator", "run", "ssp/scenario3.json", "--stop-time",
                    f"{args.stop:g}", "-o", str(out), "-q"],
            "api": [sys.executable, "-c", "import orchestrator; r = orchestrator.simulate('ssp/scenario3.json', "
                    f"stop_time={args.stop!r}, record=None); assert r.completed, r.reason"],
        }
        times = {(kind, tree): [] for kind in kinds for tree in ("base", "this")}
        per_case = {"base": [], "this": []}
        for round_ in range(args.repeat):
            for kind, cmd in kinds.items():
                for label, tree in (("base", base), ("this", ROOT)):
                    times[(kind, label)].append(_timed(cmd, tree))
            if args.cases:
                for label, tree in (("base", base), ("this", ROOT)):
                    per_case[label] += _case_walls(tree, args.cases, work / f"{label}-{round_}")
        print(f"scenario 3 for {args.stop:g} s, whole process, median of {args.repeat}, alternating; "
              f"base {args.base}, this checkout {_head()}")
        print()
        print("| kind | base (s) | this (s) | base / this |")
        print("| --- | ---: | ---: | ---: |")
        for kind in kinds:
            b, t = statistics.median(times[(kind, "base")]), statistics.median(times[(kind, "this")])
            print(f"| {kind} | {b:.2f} | {t:.2f} | {b / t:.2f} |")
        if args.cases:
            b, t = statistics.median(per_case["base"]), statistics.median(per_case["this"])
            print(f"| case (median of {len(per_case['this'])} study cases, in a campaign) | {b:.3f} | {t:.3f} | "
                  f"{b / t:.2f} |")
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, capture_output=True)
    return 0


def _case_walls(tree: Path, cases: int, out: Path) -> list[float]:
    """The wall time of each of ``cases`` study cases in a campaign run in ``tree`` (1 worker)."""
    import json

    import pandas as pd
    doc = json.loads((tree / "ssp" / "campaigns" / "uncertainty-smc-ca.json").read_text())
    doc.update(name="bench-study-cases", system=str(tree / "ssp" / "scenario3.json"), keep_logs="none",
               design={"type": "random", "samples": cases, "seed": 7})
    out.mkdir(parents=True)
    spec = out / "campaign-spec.json"
    spec.write_text(json.dumps(doc))
    r = subprocess.run([sys.executable, "-m", "orchestrator", "campaign", "run", str(spec), "-o", str(out / "run"),
                        "--workers", "1"], cwd=tree, env=_env(tree), capture_output=True, text=True, timeout=3600)
    if r.returncode != 0:
        raise RuntimeError(f"the campaign in {tree} -> {r.returncode}: {r.stderr[-800:]}")
    rows = pd.read_parquet(out / "run" / "results.parquet")
    return [float(w) for w in rows["wall_s"]]


def _head() -> str:
    r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                           capture_output=True, text=True).stdout.strip()
    return r.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


if __name__ == "__main__":
    sys.exit(main())
