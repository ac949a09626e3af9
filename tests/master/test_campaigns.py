"""Campaigns on a LocalCluster: identical results whatever the number of workers, seeded designs,
resume after the campaign process is killed, a worker that dies inside a case, invalid files, and
the expression evaluator."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fmu_harness import ROOT
from orchestrator import campaigns
from orchestrator.campaigns import design, expressions
from orchestrator.campaigns import metrics as campaign_metrics
from orchestrator.cli import main
from orchestrator.master.result import Result

SYSTEM = ROOT / "ssp" / "scenario1.json"


def write_campaign(folder: Path, **changes) -> Path:
    doc = {
        "name": "small",
        "system": str(SYSTEM),
        "stop_time": 4.0,
        "factors": {"U": {"values": [0.3, 0.6]}, "turn_deg": {"low": 10, "high": 40}, "gain": {"values": [1.0, 1.5]}},
        "set": {"plant.U0": "U", "reference.speed_table": "0 {U}", "reference.heading_table_deg": "0 {turn_deg}",
                "controller.lambda": "gain * 1.0"},
        "design": {"type": "grid", "levels": 2},
        "metrics": [
            {"name": "psi_final_deg", "kind": "final", "signal": "plant.psi", "unit": "deg"},
            {"name": "overshoot_pct", "kind": "overshoot", "signal": "plant.psi", "reference": "reference.psi_d"},
            {"name": "rudder_tv", "kind": "total_variation", "signal": "allocator.delta_cmd", "limit": "30 deg"},
        ],
        "keep_logs": "none",
    }
    doc.update(changes)
    path = folder / "campaign.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("campaign")
    c = campaigns.load(write_campaign(d))
    one = campaigns.run(c, d / "one", workers=1, progress=False, announce=lambda t: None)
    two = campaigns.run(c, d / "two", workers=2, progress=False, announce=lambda t: None)
    return c, d, one, two


def test_the_cases_are_the_full_factorial_with_the_set_expressions_applied(two_runs):
    c, *_ = two_runs
    assert len(c.cases) == 8
    combos = {(k.factors["U"], k.factors["turn_deg"], k.factors["gain"]) for k in c.cases}
    assert combos == {(u, t, g) for u in (0.3, 0.6) for t in (10.0, 40.0) for g in (1.0, 1.5)}
    case = next(k for k in c.cases if k.factors == {"U": 0.6, "turn_deg": 40.0, "gain": 1.5})
    assert case.parameters == {"plant.U0": 0.6, "reference.speed_table": "0 0.6",
                               "reference.heading_table_deg": "0 40.0", "controller.lambda": 1.5}
    assert len({k.key for k in c.cases}) == 8


def test_one_and_two_workers_give_identical_rows(two_runs):
    c, d, one, two = two_runs
    assert one["ok"] == two["ok"] == 8
    a, b = campaigns.read_rows(d / "one"), campaigns.read_rows(d / "two")
    for column in ("case", "index", "U", "turn_deg", "psi_final_deg", "overshoot_pct", "rudder_tv", "steps"):
        assert a[column].tolist() == b[column].tolist(), column
    assert b["worker"].nunique() == 2
    # The metrics are the model's: the final heading is near the commanded turn after 4 s of a 10-40 deg step.
    assert np.all(a["psi_final_deg"] > 0.5 * a["turn_deg"])


def test_a_case_rerun_alone_gives_the_same_metrics_as_in_the_campaign(two_runs, tmp_path, capsys):
    c, d, *_ = two_runs
    rows = campaigns.read_rows(d / "two").set_index("index")
    assert main(["campaign", "rerun", str(d / "two"), "5", "-o", str(tmp_path / "case5.mcap")]) == 0
    printed = dict(line.strip().split(" = ") for line in capsys.readouterr().out.splitlines() if " = " in line)
    for name in ("psi_final_deg", "overshoot_pct", "rudder_tv"):
        assert float(printed[name]) == pytest.approx(rows.loc[5, name], rel=1e-5)
    assert (tmp_path / "case5.mcap").stat().st_size > 1000


def test_status_and_report(two_runs, capsys):
    c, d, *_ = two_runs
    assert main(["campaign", "status", str(d / "two")]) == 0
    assert "8 cases: 8 ok, 0 fault, 0 timeout, 0 crashed, 0 not run yet" in capsys.readouterr().out
    assert main(["campaign", "report", str(d / "two")]) == 0
    text = (d / "two" / "report.md").read_text()
    assert "## Heatmaps over" in text and "campaign rerun" in text
    assert (d / "two" / "figures" / "heatmap_psi_final_deg.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("kind", ["lhs", "sobol", "random"])
def test_the_same_seed_gives_the_same_cases_and_another_seed_others(kind):
    fs = design.factors({"a": {"low": 0, "high": 1}, "b": {"distribution": "normal", "mean": 1.0, "std": 0.1,
                                                           "low": 0.7, "high": 1.3},
                         "c": {"values": ["x", "y", "z"]}, "d": {"distribution": "lognormal", "mu": 0.0, "sigma": 0.5}})
    first = design.cases(fs, {"type": kind, "samples": 64, "seed": 7})
    again = design.cases(design.factors({"a": {"low": 0, "high": 1}, "b": {"distribution": "normal", "mean": 1.0,
                                                                          "std": 0.1, "low": 0.7, "high": 1.3},
                                         "c": {"values": ["x", "y", "z"]},
                                         "d": {"distribution": "lognormal", "mu": 0.0, "sigma": 0.5}}),
                         {"type": kind, "samples": 64, "seed": 7})
    other = design.cases(fs, {"type": kind, "samples": 64, "seed": 8})
    assert first == again and first != other
    b = np.array([c["b"] for c in first])
    assert b.min() >= 0.7 and b.max() <= 1.3 and abs(np.median(b) - 1.0) < 0.05
    assert {c["c"] for c in first} == {"x", "y", "z"}
    assert all(c["d"] > 0 for c in first)
    if kind == "lhs":  # a Latin hypercube: one point in each of the 64 strata of every range factor
        a = np.array([c["a"] for c in first])
        assert sorted(np.floor(a * 64).astype(int)) == list(range(64))


from distributed.diagnostics.plugin import WorkerPlugin  # noqa: E402


class AbortInCase(WorkerPlugin):
    """A Dask worker plugin of the test's own (no hook in the product): the worker process aborts
    when it starts the task of case ``always`` (every attempt) or of case ``once`` (the first
    attempt, marked by a file)."""
    name = "abort-in-case"

    def __init__(self, always: str, once: str, marker: str):
        self.always, self.once, self.marker = always, once, marker

    def setup(self, worker):
        pass

    def teardown(self, worker):
        pass

    def transition(self, key, start, finish, **kwargs):
        if finish != "executing":
            return
        if self.always in str(key):
            os.abort()
        if self.once in str(key) and not os.path.exists(self.marker):
            Path(self.marker).write_text("aborted once\n")
            os.abort()


def test_a_worker_that_dies_in_a_case_costs_a_retry_and_after_repeated_deaths_the_case_is_crashed(tmp_path):
    import dask
    from distributed import Client, LocalCluster
    path = write_campaign(tmp_path, retries=1)
    c = campaigns.load(path)
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    client = Client(cluster)
    try:
        client.register_plugin(AbortInCase(f"case-{c.cases[5].key}", f"case-{c.cases[2].key}",
                                           str(tmp_path / "aborted-once")))
        summary = campaigns.run(c, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False,
                                announce=lambda t: None)
    finally:
        client.close()
        cluster.close()
    rows = campaigns.read_rows(tmp_path / "out").set_index("index")
    assert (tmp_path / "aborted-once").exists()          # case 2 killed its worker once ...
    assert rows.loc[2, "status"] == "ok"                  # ... and was retried on another
    assert rows.loc[5, "status"] == "crashed" and "died" in rows.loc[5, "reason"]
    assert summary["ok"] == 7 and summary["crashed"] == 1 and len(rows) == 8


def test_resume_after_the_campaign_process_is_killed_runs_only_what_is_missing(tmp_path):
    # cases long enough (100 s, about 0.7 s each) that the campaign still runs when its first rows land
    path = write_campaign(tmp_path, stop_time=100.0, factors={"U": {"values": [0.3, 0.4, 0.5, 0.6, 0.7]},
                                             "turn_deg": {"low": 10, "high": 40}},
                          set={"plant.U0": "U", "reference.heading_table_deg": "0 {turn_deg}"},
                          design={"type": "grid", "levels": 8})  # 40 cases
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "orchestrator", "campaign", "run", str(path), "-o", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while not list((out / "parts").glob("*.parquet")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the campaign process, its cluster and its workers
    proc.wait()
    first = campaigns.read_rows(out)
    assert 0 < len(first) < 40
    r = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = campaigns.read_rows(out)
    assert len(rows) == 40 and (rows["status"] == "ok").all() and rows["case"].is_unique
    resumed = rows[rows["run"] == 2]
    assert len(resumed) == 40 - len(first)
    assert set(resumed["case"]).isdisjoint(first["case"])
    assert not list((out / "parts").glob("*.parquet"))  # folded into results.parquet
    assert len(pd.read_parquet(out / "results.parquet")) == 40


INVALID = [
    ({"factors": {"U": {"low": 2, "high": 1}}}, "$.factors.U", "below"),
    ({"design": {"type": "lhs", "samples": 4}}, "$.design.seed", "seed"),
    ({"design": {"type": "cube"}}, "$.design.type", "is not one of"),
    ({"set": {"plant.nonexistent": 1.0}}, "$.set.plant.nonexistent", "not a variable"),
    ({"set": {"plant.psi": 1.0}}, "$.set.plant.psi", "causality output"),
    ({"set": {"plant.U0": "__import__('os').system('true')"}}, "$.set.plant.U0", "not allowed"),
    ({"set": {"plant.U0": "U * speed"}}, "$.set.plant.U0", "unknown name speed"),
    ({"metrics": [{"name": "x", "kind": "median", "signal": "plant.psi"}]}, "$.metrics[0].kind", "not a metric kind"),
    ({"metrics": [{"name": "x", "kind": "final", "signal": "plant.nothing"}]}, "$.metrics[0].signal", "not a recordable"),
    ({"metrics": [{"name": "x", "kind": "settling_time", "signal": "plant.psi", "reference": "reference.psi_d",
                   "band": "1 furlong"}]}, "$.metrics[0].band", "unknown unit"),
    ({"keep_logs": "some"}, "$.keep_logs", "is not one of"),
    ({"colour": "red"}, "$", "valid keys"),
    ({"set": {"controller.phi": "0 * gain"}}, "case 0", "phi"),
]


@pytest.mark.parametrize("change, where, why", INVALID, ids=[w for _, w, _ in INVALID])
def test_an_invalid_campaign_file_exits_2_naming_the_field(tmp_path, capsys, change, where, why):
    path = write_campaign(tmp_path, **change)
    assert main(["campaign", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: {where}" in err and why in err, err
    assert "Traceback" not in err


def test_a_case_the_fmus_would_refuse_is_reported_before_any_worker_starts(tmp_path, capsys):
    path = write_campaign(tmp_path, set={"plant.U0": "U - 0.45"})  # U0 = -0.15 for U = 0.3
    assert main(["campaign", "run", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "case 0 (U=0.3" in err
    assert not (tmp_path / "out").exists()


ARITHMETIC = ["1 + 2 * 3", "(1 + 2) * 3", "2 ** 10", "-x + 4 / y", "7 // 2 + 7 % 2", "sqrt(x) * exp(0.1)",
              "radians(90) - pi / 2", "max(x, y, 3) - min(x, y)", "abs(-x) ** 0.5", "atan2(y, x)"]
REFUSED = ["__import__('os')", "x.real", "[1, 2][0]", "(lambda: 1)()", "x if y else 1", "open('f')",
           "x < y", "[i for i in range(3)]", "y; x", "eval('1')", "max(x, key=abs)", "2 ** 100000",
           "9 ** 9 ** 9", "1 / 0", "exp(1000)", "'text'", "x and y", "{'a': 1}"]


@pytest.mark.parametrize("text", ARITHMETIC)
def test_the_evaluator_computes_arithmetic_as_python_does(text):
    values = {"x": 2.5, "y": 4.0}
    env = {"sqrt": math.sqrt, "exp": math.exp, "radians": math.radians, "pi": math.pi, "max": max, "min": min,
           "abs": abs, "atan2": math.atan2, **values}
    assert expressions.evaluate(text, values) == pytest.approx(eval(text, {"__builtins__": {}}, env), rel=1e-15)


@pytest.mark.parametrize("text", REFUSED)
def test_the_evaluator_refuses_anything_but_arithmetic(text):
    with pytest.raises(expressions.ExpressionError):
        expressions.evaluate(text, {"x": 2.0, "y": 3.0})


def test_campaign_metrics_against_signals_with_known_answers():
    t = np.linspace(0.0, 20.0, 20001)
    y = 1.0 - np.exp(-t)                      # a first-order step to 1
    ref = np.ones_like(t)
    r = Result(completed=True, steps=len(t) - 1, end_time=20.0, time=t,
               signals={"m.y": y, "m.r": ref, "m.u": np.sin(t)})
    specs = [{"name": "settle", "kind": "settling_time", "signal": "m.y", "reference": "m.r", "band": 0.02},
             {"name": "final", "kind": "final", "signal": "m.y"},
             {"name": "iae", "kind": "iae", "signal": "m.y", "reference": "m.r"},
             {"name": "mean_late", "kind": "mean", "signal": "m.u", "after": 0.0, "before": 2 * math.pi},
             {"name": "rms", "kind": "rms", "signal": "m.u", "before": 2 * math.pi},
             {"name": "at_limit", "kind": "fraction_at_limit", "signal": "m.u", "limit": 1.0, "fraction": 0.5,
              "before": 6 * math.pi},
             {"name": "deg", "kind": "max", "signal": "m.u", "unit": "deg"}]
    out = campaign_metrics.compute(r, specs)
    assert out["settle"] == pytest.approx(math.log(50.0), abs=1e-3)       # exp(-T) = 0.02
    assert out["final"] == pytest.approx(1.0 - math.exp(-20.0))
    assert out["iae"] == pytest.approx(1.0 - math.exp(-20.0), rel=1e-6)   # integral of exp(-t)
    assert out["mean_late"] == pytest.approx(0.0, abs=1e-5)
    assert out["rms"] == pytest.approx(math.sqrt(0.5), rel=1e-4)  # the window ends at the last sample <= 2 pi
    assert out["at_limit"] == pytest.approx(2.0 / 3.0, abs=2e-3)         # |sin| >= 0.5 two thirds of the time
    assert out["deg"] == pytest.approx(180.0 / math.pi, rel=1e-6)
    assert campaign_metrics.quantity("30 deg", "limit") == pytest.approx(math.radians(30))


def test_campaign_settling_needs_the_hold_and_the_ripple_kind_measures_a_steady_oscillation():
    t = np.linspace(0.0, 40.0, 40001)
    wobble = 1.5 * np.sin(2 * math.pi * (t - 40.0) / 8.0)     # +-1.5 around 0, inside +-1 at the end
    r = Result(completed=True, steps=len(t) - 1, end_time=40.0, time=t,
               signals={"m.y": 5.0 + wobble, "m.r": np.full_like(t, 5.0)})
    base = {"kind": "settling_time", "signal": "m.y", "reference": "m.r", "band": 1.0}
    specs = [{"name": "settle", **base}, {"name": "no_hold", **base, "hold": "0 s"},
             {"name": "p2p", "kind": "ripple", "signal": "m.y", "reference": "m.r", "window": "16 s"},
             {"name": "p2p_raw", "kind": "ripple", "signal": "m.y", "window": 16.0, "after": 20.0}]
    out = campaign_metrics.compute(r, specs)
    assert out["settle"] == math.inf and out["no_hold"] > 39.0
    assert out["p2p"] == pytest.approx(3.0, rel=1e-4) and out["p2p_raw"] == pytest.approx(3.0, rel=1e-4)
    with pytest.raises(campaign_metrics.MetricError, match="needs 'window'"):
        campaign_metrics.check({"name": "x", "kind": "ripple", "signal": "m.y"}, "metrics[0]")
    with pytest.raises(campaign_metrics.MetricError, match=r"metrics\[0\].hold"):
        campaign_metrics.check({**base, "name": "x", "hold": "-1 s"}, "metrics[0]")


def test_ctrl_c_stops_the_campaign_cleanly_with_the_rows_so_far_on_disk(tmp_path):
    # cases long enough (200 s, about 1.5 s each) that the campaign is still running at Ctrl-C
    path = write_campaign(tmp_path, stop_time=200.0, factors={"U": {"values": [0.3, 0.4, 0.5, 0.6, 0.7]},
                                             "turn_deg": {"low": 10, "high": 40}},
                          set={"plant.U0": "U", "reference.heading_table_deg": "0 {turn_deg}"},
                          design={"type": "grid", "levels": 8})
    out = tmp_path / "out"
    # SIGINT as a terminal's foreground job has it: a test runner started in the background (a
    # shell without job control) hands its children SIGINT ignored, and Python then never raises
    # KeyboardInterrupt
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "campaign", "run", str(path), "-o", str(out),
                             "--workers", "2"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not list((out / "parts").glob("*.parquet")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C reaches the whole group
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    rows = campaigns.read_rows(out)
    assert 0 < len(rows) < 40 and (rows["status"] == "ok").all()


def test_resume_after_the_file_changed_keeps_only_the_current_cases(tmp_path):
    path = write_campaign(tmp_path, factors={"U": {"values": [0.3, 0.6]}}, set={"plant.U0": "U"},
                          design={"type": "grid"})
    out = tmp_path / "out"
    campaigns.run(campaigns.load(path), out, workers=1, progress=False, announce=lambda t: None)
    # the same two cases, one of them changed: U = 0.6 becomes 0.7
    path = write_campaign(tmp_path, factors={"U": {"values": [0.3, 0.7]}}, set={"plant.U0": "U"},
                          design={"type": "grid"})
    said = []
    summary = campaigns.run(campaigns.load(path), out, workers=1, resume=True, progress=False, announce=said.append)
    assert summary["ran"] == 1 and any("1 rows" in s and "superseded" in s for s in said)
    rows = campaigns.read_rows(out)
    assert sorted(rows["U"]) == [0.3, 0.7] and len(pd.read_parquet(out / "results.parquet")) == 2
    assert list(pd.read_parquet(out / "superseded.parquet")["U"]) == [0.6]


def test_the_heartbeat_record_of_our_own_shutdown_is_dropped_and_every_other_record_kept():
    """dask/distributed#7105: a worker whose heartbeat meets the scheduler our shutdown already
    closed logs an ERROR with a traceback. Before closing its own LocalCluster the runner installs,
    on each worker, a filter that drops that record alone."""
    import logging
    from orchestrator.campaigns import runner
    log = logging.getLogger("distributed.worker")
    kept = []

    class Keep(logging.Handler):
        def emit(self, record):
            kept.append(record.getMessage())
    handler, before = Keep(level=logging.DEBUG), list(log.filters)
    log.addHandler(handler)
    try:
        runner._quiet_heartbeat_at_close()
        runner._quiet_heartbeat_at_close()  # twice, one filter
        assert len(log.filters) == len(before) + 1
        log.error("Failed to communicate with scheduler during heartbeat.")
        log.error("Unexpected exception during heartbeat. Closing worker.")
        log.warning("Scheduler was unaware of this worker; shutting down.")
    finally:
        log.removeHandler(handler)
        log.filters[:] = before
    assert kept == ["Unexpected exception during heartbeat. Closing worker.",
                    "Scheduler was unaware of this worker; shutting down."]
