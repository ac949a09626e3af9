"""``python -m auv_study reproduce``: every scenario with every controller, the figures, the
metrics tables and the paper's claims checked against the runs.

The runs go two at a time in worker processes (pythonfmu FMUs share one interpreter per process;
two cores, two processes), each through ``orchestrator.simulate`` with its MCAP log.
"""
from __future__ import annotations

import json
import math
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from components.models.physics import VehicleModel

from . import paper
from .metrics import Metrics, fmt, run_metrics, table
from .paper import BANG_BANG_S3, S2_STEPS, S3_SPEED, S3_TURN_RAD, WINDOWS

SCENARIO_FILES = [f"scenario{n}{v}" for n in (1, 2, 3) for v in ("", "_rudder", "_pid")] + \
                 ["scenario3_paper_gains", "scenario3_refmodel", "scenario3_planned", "scenario3_best"]


def _run(system_file: str, log: str) -> str:
    import orchestrator
    result = orchestrator.simulate(system_file, output=log, record=None, build=False)
    if not result.completed:
        raise RuntimeError(f"{Path(system_file).stem}: run failed: {result.reason}")
    return system_file


def run_all(out: Path, ssp_dir: Path | None = None, progress: bool = True, jobs: int = 2,
            names=SCENARIO_FILES) -> dict[str, Path]:
    import build_fmus

    from . import examples
    ssp_dir = ssp_dir or examples.systems(out)  # ssp/ in a checkout, a copy in out/systems if installed
    build_fmus.build(quiet=True)  # once, before the runs start in parallel
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    logs = {name: runs_dir / f"{name}.mcap" for name in names}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(logs), desc="reproduce", unit="run", file=sys.stderr)
    # fork: the workers start at once, with the FMUs already built by this process
    import time
    started, done = time.monotonic(), 0
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("fork")) as pool:
        futures = {pool.submit(_run, str(ssp_dir / f"{n}.json"), str(logs[n])): n for n in logs}
        for future in as_completed(futures):
            future.result()
            done += 1
            if bar is not None:
                bar.update(1)
            else:  # off a terminal: one line a run, for a log file or CI
                print(f"reproduce: {futures[future]} done ({done} of {len(logs)}, {time.monotonic() - started:.0f} s)",
                      file=sys.stderr, flush=True)
    if bar is not None:
        bar.close()
    return logs


def claims(m: dict[str, Metrics], logs: dict[str, Path]) -> list[tuple[str, str, str, bool]]:
    """(claim, what the paper says, what the runs give, reproduced?)."""
    import numpy as np
    from orchestrator.records.logs import read_channels
    p_ = paper

    out = []
    s1, s1p = m["scenario1"], m["scenario1_pid"]
    out.append(("S1: SMC-CA settles within 1° in about 5 s", "≈ 5 s",
                f"{s1.settling_1deg_s:.2f} s", s1.settling_1deg_s <= p_.S1_SETTLING_MAX_S))
    out.append(("S1: SMC-CA has no steady error and no overshoot", "zero steady error",
                f"mean {s1.steady_mean_deg:+.3f}°, overshoot {s1.overshoot_pct:.1f} %",
                abs(s1.steady_mean_deg) < p_.S1_STEADY_MEAN_MAX_DEG and s1.overshoot_pct <= p_.NO_OVERSHOOT_MAX_PCT))
    out.append(("S1: PID oscillates about ±4°", "±4°, not decaying",
                f"{s1p.steady_p2p_deg:.1f}° peak to peak (±{s1p.steady_p2p_deg / 2:.1f}°)", s1p.steady_p2p_deg >= p_.S1_PID_RIPPLE_MIN_DEG))
    b_low = run_metrics(logs["scenario1"], p_.S1_WINDOW_LOW_SPEED).bow_share_before
    b_high = run_metrics(logs["scenario1"], p_.S1_WINDOW_HIGH_SPEED).bow_share_after
    out.append(("S1: bow thruster dominant at 0.4 m/s, near zero after the speed doubles", "dominant / ≈ 0",
                f"{b_low:.0%} of the moment at 10-40 s, {b_high:.0%} at 50-80 s", b_low >= p_.BOW_SHARE_LOW_SPEED_MIN and b_high <= p_.BOW_SHARE_HIGH_SPEED_MAX))
    steps = [run_metrics(logs["scenario2"], w).overshoot_pct for w in S2_STEPS]
    out.append(("S2: SMC-CA tracks each step without overshoot", "no overshoot",
                f"overshoot {', '.join(f'{x:.1f}' for x in steps)} % (disturbance ripple ≈ 5 % of 10°)",
                max(steps) <= p_.S2_OVERSHOOT_MAX_PCT))
    r2 = m["scenario2_rudder"]
    out.append(("S2: rudder-only SMC pins the rudder at its limit", "at ±30° repeatedly",
                f"rudder saturated {r2.sat_rudder:.0%} of the time", r2.sat_rudder >= p_.S2_RUDDER_SATURATED_MIN))
    p = {k: np.asarray(v) for k, v in read_channels(logs["scenario3"], ["/plant"])["/plant"].items()}
    turn = (p["t"] >= p_.S3_SATURATION_WINDOW[0]) & (p["t"] <= p_.S3_SATURATION_WINDOW[1])
    together = turn & (p["delta"] <= math.radians(p_.S3_SATURATED_RUDDER_DEG)) & (p["u_bow"] <= p_.S3_SATURATED_BOW)
    out.append(("S3: rudder and bow thruster saturate together at the turn", "−30° and −1 together",
                f"δ ≤ −29° and u_bow ≤ −0.9 together for {np.count_nonzero(together) * 0.01:.2f} s "
                f"(commands at both limits {m['scenario3'].both_commands_saturated * window_length('scenario3'):.2f} s)",
                bool(np.any(together))))
    s3, s3r = m["scenario3"], m["scenario3_rudder"]
    out.append(("S3: SMC-CA settles in about 8 s after the 90° step", "≈ 8 s",
                f"{s3.settling_1deg_s:.2f} s (1° band)", s3.settling_1deg_s <= p_.S3_SETTLING_PAPER_S))
    out.append(("S3: allocation is faster than the rudder alone", "faster",
                f"rudder-only {s3r.settling_1deg_s:.2f} s = {s3r.settling_1deg_s / s3.settling_1deg_s:.2f} × SMC-CA",
                s3r.settling_1deg_s >= p_.S3_RUDDER_SLOWER_FACTOR * s3.settling_1deg_s))
    pg = m["scenario3_paper_gains"]
    out.append(("The paper's gains λ=50, K=3, φ=0.01 give these results", "as above",
                ("S3 never settles" if math.isinf(pg.settling_1deg_s) else f"S3 settles in {pg.settling_1deg_s:.1f} s")
                + f"; mean error over the last 16 s {pg.steady_mean_deg:+.1f}°",
                pg.settling_1deg_s <= p_.PAPER_GAINS_SETTLING_MAX_S))
    return out


GENERATED = '<!-- generated: "{}" -->'  # a page's block that copies the summary's section of that title
END = "<!-- end generated -->"


def sections(summary: str) -> dict[str, str]:
    """The summary's sections by their ``## `` titles, each its text without the title."""
    out = {}
    for part in summary.split("\n## ")[1:]:
        title, _, body = part.partition("\n")
        out[title.strip()] = body.strip("\n")
    return out


def fill(page: str, summary: str, where: str = "the page") -> str:
    """``page`` with each generated block replaced by the summary's section it names: the page's
    figures then come from the same run as the summary, never typed by hand."""
    import re
    found = sections(summary)
    pattern = re.compile(r'<!-- generated: "([^"]+)" -->\n.*?' + re.escape(END), re.S)

    def replace(m):
        if m.group(1) not in found:
            raise KeyError(f"{where}: the block {m.group(1)!r} names no section of the summary; "
                           f"its sections: {', '.join(found)}")
        return f"{GENERATED.format(m.group(1))}\n{found[m.group(1)]}\n{END}"
    return pattern.sub(replace, page)


def reproduce(out: Path, progress: bool = True, doc: Path | None = None) -> Path:
    """Run everything into ``out``; with ``doc``, fill that page's generated blocks from the summary."""
    out = Path(out)
    logs = run_all(out, progress=progress)
    if not progress:
        print("reproduce: metrics, figures and the bound (CasADi) ...", file=sys.stderr, flush=True)
    m = {name: run_metrics(path, WINDOWS[name.split("_")[0]]) for name, path in logs.items()}
    from .plotting import plot
    # The paper's gains limit-cycle over the whole run: their own figures, beside SMC-CA.
    figures = plot([logs[n] for n in SCENARIO_FILES if "paper_gains" not in n], out / "figures")
    figures += plot([logs["scenario3"], logs["scenario3_paper_gains"]], out / "figures", group="scenario3_paper_gains")

    lines = ["# Reproduction of the paper's comparison", "",
             "Generated by `python -m auv_study reproduce`; every number is read from the MCAP logs in "
             "`runs/`. Windows: scenario 1 and 2 the whole run, scenario 3 from the turn at 30 s.", ""]
    for scenario in ("scenario1", "scenario2", "scenario3"):
        names = [n for n in SCENARIO_FILES if n.split("_")[0] == scenario]
        a, b = WINDOWS[scenario]
        several_steps = scenario == "scenario2"  # its step responses are in the step-by-step table
        lines += [f"## {scenario.capitalize()} (window {a:g}-{b:g} s)", "",
                  table([m[n] for n in names], step_response=not several_steps), ""]
    lines += ["## Scenario 2, step by step (SMC-CA / rudder-only / PID-CA)", "",
              "| step window | settling 1° (s) | overshoot (%) | rudder saturated |", "| --- | ---: | ---: | ---: |"]
    for w in S2_STEPS:
        row = [run_metrics(logs[n], w) for n in ("scenario2", "scenario2_rudder", "scenario2_pid")]
        lines.append(f"| {w[0]:g}-{w[1]:g} s | " + " / ".join(fmt(r.settling_1deg_s, "{:.2f}") for r in row) + " | "
                     + " / ".join(f"{r.overshoot_pct:.1f}" for r in row) + " | "
                     + " / ".join(f"{r.sat_rudder:.0%}" for r in row) + " |")
    rm = m["scenario3_refmodel"]
    lines += ["", "## The paper's claims", "", "| claim | paper | these runs | reproduced |", "| --- | --- | --- | --- |"]
    for claim, theirs, ours, ok in claims(m, logs):
        lines.append(f"| {claim} | {theirs} | {ours} | {'yes' if ok else '**no**'} |")
    lines += ["", "## Beyond the paper: scenario 3 towards the bang-bang bound", "",
              f"Bang-bang bound (no damping, full authority {VehicleModel().tau_max(0.4):.2f} N·m at 0.4 m/s): "
              f"{BANG_BANG_S3:.1f} s. "
              f"SMC-CA: {s3_fmt(m['scenario3'])}; SMC-CA + reference model: {s3_fmt(rm)}; "
              f"SMC-CA + planned reference: {s3_fmt(m['scenario3_planned'])}; the recommended controller "
              f"(observer, governed planned reference, lag-compensated allocator): {s3_fmt(m['scenario3_best'])}.", ""]
    from orchestrator.extras import MissingExtra
    from .bound import minimum_settling_time
    try:
        bound = minimum_settling_time(S3_TURN_RAD, S3_SPEED, disturbance=True,
                                      disturbance_time0=WINDOWS["scenario3"][0])
        lines += _bound_section(bound, m)
    except MissingExtra as err:  # the comparison stands without it; the page says what is missing
        print(f"reproduce: the physical limit is left out: {err}", file=sys.stderr)
        lines += ["## The physical limit of scenario 3's turn", "", f"Not computed here: {err}.", ""]
    lines += ["## Figures", ""] + [f"![{f.stem}](figures/{f.name})" for f in figures] + [""]
    (out / "summary.md").write_text("\n".join(lines))
    if doc is not None:
        doc.write_text(fill(doc.read_text(), "\n".join(lines), str(doc)))
    (out / "metrics.json").write_text(json.dumps({n: x.as_dict() for n, x in m.items()}, indent=1, default=str))
    return out / "summary.md"


def _bound_section(bound, m) -> list[str]:
    lines = ["## The physical limit of scenario 3's turn", "",
              f"The shortest time after which the vehicle can stay within 1° of the new heading, with both "
              f"actuators' amplitude, rate and lag, B(U) and d33(U, r) at 0.4 m/s and the disturbance as in the run "
              f"(`python -m auv_study bound --step-deg 90 --speed 0.4 --disturbance --disturbance-t0 30`): "
              f"**{bound.time_s:.2f} s** (bang-bang, no damping, instant actuators: {BANG_BANG_S3:.2f} s).", "",
              "| controller | settling 1° (s) | settling / bound |", "| --- | ---: | ---: |"]
    for n in [n for n in SCENARIO_FILES if n.startswith("scenario3")]:
        x = m[n]
        lines.append(f"| {x.controller} | {fmt(x.settling_1deg_s, '{:.2f}')} | "
                     f"{fmt(x.settling_1deg_s / bound.time_s, '{:.2f}')} |")
    return lines + [""]


def window_length(scenario: str) -> float:
    a, b = WINDOWS[scenario]
    return b - a


def s3_fmt(x: Metrics) -> str:
    return (f"settles in {fmt(x.settling_1deg_s, '{:.2f}')} s, overshoot {x.overshoot_pct:.1f} %, "
            f"rudder TV {x.tv_rudder:.1f}, bow TV {x.tv_bow:.1f}")
