"""``python -m auv_study COMMAND``: metrics and figures of heading runs, and the paper's comparison."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from orchestrator.cli_args import finite_float

EXIT_FAILED, EXIT_INVALID = 1, 2


def cmd_metrics(args) -> int:
    from .metrics import parse_window, run_metrics, table

    try:
        window = parse_window(args.window) if args.window else None
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    if not (args.hold >= 0 and args.hold < float("inf")):
        print(f"error: --hold {args.hold}: valid is a time >= 0 s", file=sys.stderr)
        return EXIT_INVALID
    results = []
    for path in args.files:
        try:
            results.append(run_metrics(Path(path), window, args.hold))
        except KeyError as err:
            print(f"error: {path}: the log has no channel or variable {err} that the metrics need "
                  f"(a heading-loop run logs /plant, /reference, /allocator)", file=sys.stderr)
            return EXIT_INVALID
        except Exception as err:
            print(f"error: {path}: cannot read the log ({type(err).__name__}: {err})", file=sys.stderr)
            return EXIT_INVALID
    if args.json:
        print(json.dumps([r.as_dict() for r in results], indent=1, default=str))
    else:
        print(table(results))
    return 0


def refused_folder(folder: str) -> bool:
    """An output folder must be a folder, or creatable as one, and writable (the files written
    into it are this package's own: figures, summary.md, metrics.json, runs/*.mcap)."""
    path = Path(folder)
    problem = ""
    try:
        if path.exists() and not path.is_dir():
            problem = "exists and is not a folder; give a folder for the figures and tables"
        else:
            path.mkdir(parents=True, exist_ok=True)
            if not os.access(path, os.W_OK):
                problem = "is not writable"
    except (OSError, ValueError) as err:
        problem = f"cannot be made ({err})"
    if problem:
        print(f"error: {str(path)[:200]}: {problem}", file=sys.stderr)
    return bool(problem)


def cmd_plot(args) -> int:
    from .plotting import plot

    if refused_folder(args.output):
        return EXIT_INVALID
    try:
        written = plot([Path(f) for f in args.files], Path(args.output))
    except Exception as err:
        print(f"error: cannot plot ({type(err).__name__}: {err})", file=sys.stderr)
        return EXIT_INVALID
    for path in written:
        print(path)
    return 0


def cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    if refused_folder(args.output):
        return EXIT_INVALID
    doc = Path(args.doc) if args.doc else None
    if doc is not None and not doc.is_file():
        print(f"error: --doc {args.doc}: no such page (it must exist, with its generated blocks)", file=sys.stderr)
        return EXIT_INVALID
    try:
        summary = reproduce(Path(args.output), progress=sys.stderr.isatty(), doc=doc)
    except (RuntimeError, KeyError) as err:
        print(f"failed: {err.args[0] if isinstance(err, KeyError) else err}", file=sys.stderr)
        return EXIT_FAILED
    print(f"wrote {summary} and the figures beside it" + (f", and filled {doc}'s generated blocks" if doc else ""))
    return 0


def cmd_examples(args) -> int:
    from .examples import FMU_FOLDER, write

    if refused_folder(args.output):
        return EXIT_INVALID
    folder = Path(args.output)
    try:
        written = write(folder, force=args.force)
    except OSError as err:
        print(f"error: cannot write into {str(args.output)[:200]}: {err}", file=sys.stderr)
        return EXIT_INVALID
    systems = [p for p in written.files if p.parent == folder]
    fmus = (f"its {FMU_FOLDER}/ holds the {len(written.fmus_copied)} FMUs already built" if written.fmus_copied
            else f"the FMUs are built into its {FMU_FOLDER}/ on first use")
    print(f"wrote {len(systems)} scenario files and {len(written.files) - len(systems)} campaign files into "
          f"{args.output} ({fmus}); run one: python -m orchestrator run {folder / 'scenario3.json'}")
    if written.kept:
        names = ", ".join(str(p.relative_to(folder)) for p in written.kept[:5])
        more = f" and {len(written.kept) - 5} more" if len(written.kept) > 5 else ""
        plural = "s" if len(written.kept) > 1 else ""
        print(f"kept {len(written.kept)} file{plural} changed since written ({names}{more}): "
              f"--force replaces them with the shipped ones", file=sys.stderr)
    return 0


def cmd_bound(args) -> int:
    import math
    from .bound import minimum_settling_time, require_optimiser
    require_optimiser()

    if not (args.speed >= 0 and math.isfinite(args.speed)) or not (0 < abs(args.step_deg) <= 360) \
            or not (0 < args.band_deg < abs(args.step_deg)):
        print("error: valid are --speed >= 0 m/s, 0 < |--step-deg| <= 360 and 0 < --band-deg < |--step-deg|",
              file=sys.stderr)
        return EXIT_INVALID
    import time
    started = time.monotonic()
    print(f"bound: solving the optimal control problem (CasADi, IPOPT) for {args.step_deg:g} deg at "
          f"{args.speed:g} m/s ...", file=sys.stderr, flush=True)
    b = minimum_settling_time(math.radians(args.step_deg), args.speed, math.radians(args.band_deg),
                              disturbance=args.disturbance, disturbance_time0=args.disturbance_t0,
                              stop_on_target=args.stop_on_target)
    print(f"bound: {b.status} in {time.monotonic() - started:.1f} s", file=sys.stderr, flush=True)
    if b.status != "solved":
        print(f"failed: {b.status}", file=sys.stderr)
        return EXIT_FAILED
    if args.json:
        print(json.dumps({"bound_s": b.time_s, "bang_bang_s": b.bang_bang_s, "step_deg": args.step_deg,
                          "speed": args.speed, "band_deg": args.band_deg, "hold_s": b.hold_s,
                          "disturbance": args.disturbance, "stop_on_target": args.stop_on_target}))
    else:
        print(f"{args.step_deg:g} deg at {args.speed:g} m/s, band {args.band_deg:g} deg"
              f"{' with the disturbance' if args.disturbance else ''}"
              f"{', stopping on the target (never past it, at rest on it)' if args.stop_on_target else ''}"
              f": the shortest settling time is "
              f"{b.time_s:.3f} s (bang-bang without damping or actuator dynamics: {b.bang_bang_s:.3f} s; "
              f"the band held {b.hold_s:.2f} s after it)")
    return 0


def cmd_robustness(args) -> int:
    from orchestrator.extras import campaigns
    from .bound import require_optimiser
    campaigns("auv_study robustness (its campaigns)")
    require_optimiser()
    from .robustness import CONTROLLERS, main_run

    unknown = sorted(set(args.controllers or ()) - set(CONTROLLERS))
    if unknown:
        print(f"error: --controllers {' '.join(unknown)}: valid are {' '.join(CONTROLLERS)}", file=sys.stderr)
        return EXIT_INVALID
    if args.report_only:
        if not Path(args.output).is_dir():  # nothing to report from: say so, make nothing
            print(f"error: {str(args.output)[:200]}: no envelope results; run `python -m auv_study robustness` "
                  f"first (without --report-only)", file=sys.stderr)
            return EXIT_INVALID
    elif refused_folder(args.output):
        return EXIT_INVALID
    return main_run(args)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m auv_study",
                                description="The AUV heading loop: metrics, figures, the paper's comparison.")
    from orchestrator.cli import PrintVersion

    class StudyVersion(PrintVersion):
        name = "auv_study"
    p.add_argument("--version", action=StudyVersion, nargs=0,
                   help="the versions of this package, Python, fmpy, pythonfmu, piqp and numpy")
    sub = p.add_subparsers(dest="command", required=True)
    met = sub.add_parser("metrics", help="settling time, overshoot, IAE, effort, saturation ... of runs")
    met.add_argument("files", nargs="+", metavar="RUN.mcap", help="logs of heading-loop runs")
    met.add_argument("--window", metavar="A:B", help="time window in s (default: the whole run)")
    met.add_argument("--hold", type=finite_float, default=5.0, metavar="S",
                     help="a settling counts only if the heading then stays in its band for S s and to the "
                          "window's end (default 5)")
    met.add_argument("--json", action="store_true", help="print the metrics as JSON")
    met.set_defaults(func=cmd_metrics)

    plo = sub.add_parser("plot", help="the paper's figures of one or more runs, overlaid per scenario")
    plo.add_argument("files", nargs="+", metavar="RUN.mcap", help="logs of heading-loop runs, overlaid per scenario")
    plo.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the figures")
    plo.set_defaults(func=cmd_plot)

    bnd = sub.add_parser("bound", help="the physical limit: the shortest settling time of a heading step (CasADi)")
    bnd.add_argument("--speed", type=finite_float, default=0.4, help="constant speed, m/s (default 0.4)")
    bnd.add_argument("--step-deg", type=finite_float, default=90.0, help="the heading step, deg (default 90)")
    bnd.add_argument("--band-deg", type=finite_float, default=1.0, help="the settling band, deg (default 1)")
    bnd.add_argument("--disturbance", action="store_true", help="with the plant's sinusoidal disturbance")
    bnd.add_argument("--disturbance-t0", type=finite_float, default=0.0, help="the time the step starts at (its phase)")
    bnd.add_argument("--stop-on-target", action="store_true",
                     help="the bound of a controller that stops on its target: never past it, at rest on it at the end")
    bnd.add_argument("--json", action="store_true", help="print the bound as JSON")
    bnd.set_defaults(func=cmd_bound)

    rob = sub.add_parser("robustness", help="the speed envelope and model-uncertainty campaigns of every "
                                            "controller, their bounds, and docs/robustness.md's results")
    rob.add_argument("-o", "--output", default="runs/robustness", metavar="DIR",
                     help="campaign results (resumed when present; default runs/robustness)")
    rob.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: the cores)")
    rob.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler instead")
    rob.add_argument("--controllers", nargs="+", metavar="NAME",
                     help="only these (smc-ca smc-rudder pid-ca smc-ca-refmodel smc-ca-planned)")
    rob.add_argument("--report-only", action="store_true", help="write the page from the results already in DIR")
    rob.add_argument("--doc", default="docs/robustness.md",
                     help="the page to write (default docs/robustness.md; its figures go to robustness/ beside it)")
    rob.set_defaults(func=cmd_robustness)

    exa = sub.add_parser("examples", help="write the scenario and campaign files into a folder, to run from there")
    exa.add_argument("-o", "--output", required=True, metavar="DIR",
                     help="the folder (its campaigns/ beside the scenarios, the FMUs in its fmus/, built "
                          "there on first use)")
    exa.add_argument("--force", action="store_true",
                     help="replace files changed since they were written (kept and named otherwise)")
    exa.set_defaults(func=cmd_examples)

    rep = sub.add_parser("reproduce", help="all scenarios and controllers: figures, metrics, claims")
    rep.add_argument("-o", "--output", default="runs/reproduce", metavar="DIR",
                     help="folder for the logs, figures, summary.md and metrics.json (default runs/reproduce)")
    rep.add_argument("--doc", metavar="PAGE.md",
                     help="also fill this page's generated blocks from the summary (docs/results.md: "
                          "<!-- generated: \"SECTION\" --> ... <!-- end generated -->)")
    rep.set_defaults(func=cmd_reproduce)
    return p


def main(argv: list[str] | None = None) -> int:
    from orchestrator.extras import MissingExtra
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except MissingExtra as err:  # a command of an extra the install lacks: one line naming it
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID


if __name__ == "__main__":
    sys.exit(main())
