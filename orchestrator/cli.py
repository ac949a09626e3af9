"""Command line: ``python -m orchestrator COMMAND ...`` (run ``--help`` for each command)."""
from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from .errors import InvalidSystem, Problems, nearest
from .system import System, load, parse_assignment

EXIT_INVALID, EXIT_FAILED, EXIT_INTERRUPTED = 2, 1, 130


def _print_problems(problems: Problems) -> None:
    for line in problems.errors:
        print(f"error: {line}", file=sys.stderr)
    for line in problems.warnings:
        print(f"warning: {line}", file=sys.stderr)


def apply_overrides(system: System, args) -> dict:
    """Command-line changes to the system; returns them for the log's metadata."""
    overrides: dict = {}
    problems = Problems(system.path)
    if getattr(args, "stop_time", None) is not None:
        system.stop = overrides["stop"] = float(args.stop_time)
    if getattr(args, "step", None) is not None:
        system.step = overrides["step"] = float(args.step)
    if getattr(args, "algorithm", None):
        system.algorithm = overrides["algorithm"] = args.algorithm
    for text in getattr(args, "set", None) or []:
        try:
            target, value = parse_assignment(text)
        except ValueError as err:
            problems.error("--set", str(err))
            continue
        names = [c.name for c in system.components]
        if target.component not in names:
            problems.error(f"--set {text}", f"unknown component '{target.component}'"
                                            f"{nearest(target.component, names)}; components: {', '.join(names)}")
            continue
        system.component(target.component).parameters[target.variable] = value
        overrides.setdefault("set", {})[str(target)] = value
    if getattr(args, "output", None):
        system.mcap = Path(args.output)
        overrides["output"] = args.output
    problems.raise_if_any()
    return overrides


def ensure_fmus(system: System, quiet: bool) -> None:
    """Build this project's FMUs that the system uses and that are missing or out of date."""
    import build_fmus

    by_dir: dict[Path, list[str]] = {}
    for comp in system.components:
        if comp.fmu.suffix == ".fmu" and comp.fmu.stem in build_fmus.FMU_NAMES:
            by_dir.setdefault(comp.fmu.parent, []).append(comp.fmu.stem)
    for folder, names in by_dir.items():
        todo = build_fmus.outdated(folder, tuple(dict.fromkeys(names)))
        if todo:
            if not quiet:
                print(f"building {', '.join(todo)} into {folder}", file=sys.stderr)
            build_fmus.build(folder, tuple(todo), quiet=True)


def load_and_check(path: str, args=None, build: bool = False, quiet: bool = False):
    from .validate import check

    system = load(path)
    overrides = apply_overrides(system, args) if args is not None else {}
    if build:
        ensure_fmus(system, quiet)
    mds, problems = check(system)
    return system, mds, problems, overrides


def cmd_validate(args) -> int:
    try:
        system, mds, problems, _ = load_and_check(args.file)
    except InvalidSystem as err:
        _print_problems(err.problems)
        return EXIT_INVALID
    _print_problems(problems)
    print(f"{args.file}: valid: {len(system.components)} components, {len(system.connections)} connections, "
          f"{system.steps} steps of {system.step:g} s ({system.algorithm})")
    return 0


def cmd_run(args) -> int:
    from .execution import Execution
    from .observers import McapLogger, Progress

    try:
        system, mds, problems, overrides = load_and_check(args.file, args, build=not args.no_build,
                                                          quiet=args.quiet)
    except InvalidSystem as err:
        _print_problems(err.problems)
        return EXIT_INVALID
    if not args.quiet:
        _print_problems(problems)
    out = system.output_path()
    logger = McapLogger(out, system.flush_interval, system.signals)
    progress = Progress(system.steps, system.name, enabled=None if not args.quiet else False)
    execution = Execution(system, mds, logger, progress, overrides)
    for warning in problems.warnings:
        execution.log("orchestrator", 1, warning, system.start)

    def on_signal(signum, frame):
        name = signal.Signals(signum).name
        execution.request_stop(f"{name} received", EXIT_INTERRUPTED if signum == signal.SIGINT else EXIT_FAILED)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        result = execution.run()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    summary = (f"{system.name}: {result.steps} steps, {result.simulated:.2f} s simulated in "
               f"{result.wall_time:.2f} s wall ({result.real_time_factor:.1f}x real time), "
               f"{result.messages} messages -> {out}")
    if result.completed:
        print(summary)
        return 0
    print(f"failed: {result.reason}", file=sys.stderr)
    print(summary, file=sys.stderr)
    return result.exit_code or EXIT_FAILED


def cmd_info(args) -> int:
    from .mcap_tools import info

    try:
        data = info(Path(args.file))
    except Exception as err:
        print(f"error: {args.file}: cannot read as a finished MCAP file ({type(err).__name__}: {err}); "
              f"if the run was killed, try `python -m orchestrator recover {args.file} -o FIXED.mcap`",
              file=sys.stderr)
        return EXIT_INVALID
    if args.json:
        print(json.dumps(data, indent=1))
        return 0
    print(f"{data['file']}: {data['messages']} messages in {data['chunks']} chunks, "
          f"t = {data['start_s']:g} .. {data['end_s']:g} s")
    for topic, count in data["channels"].items():
        print(f"  {topic:<16} {count:>8} messages")
    for name, values in data["metadata"].items():
        if name.startswith("parameters/"):
            print(f"  {name}: {len(values)} parameters")
        else:
            print(f"  {name}: " + ", ".join(f"{k}={v}" for k, v in values.items()))
    if data["attachments"]:
        print(f"  attachments: {', '.join(data['attachments'])}")
    return 0


def cmd_recover(args) -> int:
    from .mcap_tools import recover

    try:
        r = recover(Path(args.file), Path(args.output))
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    print(f"{args.output}: recovered {r['messages']} messages on {r['channels']} channels, "
          f"up to t = {r['last_time_s']:g} s" + (f" (the tail was cut: {r['tail']})" if r["tail"] else ""))
    return 0


def cmd_metrics(args) -> int:
    from .metrics import parse_window, run_metrics, table

    try:
        window = parse_window(args.window) if args.window else None
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    results = []
    for path in args.files:
        try:
            results.append(run_metrics(Path(path), window))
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


def cmd_plot(args) -> int:
    from .plotting import plot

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

    try:
        summary = reproduce(Path(args.output), progress=sys.stderr.isatty())
    except RuntimeError as err:
        print(f"failed: {err}", file=sys.stderr)
        return EXIT_FAILED
    print(f"wrote {summary} and the figures beside it")
    return 0


def _export(args, export) -> int:
    try:
        system, mds, problems, _ = load_and_check(args.file, build=True, quiet=True)
        out = export(system, mds, Path(args.output))
    except InvalidSystem as err:
        _print_problems(err.problems)
        return EXIT_INVALID
    except RuntimeError as err:
        print(f"failed: {err}", file=sys.stderr)
        return EXIT_FAILED
    print(f"wrote {out}: {len(system.components)} components, {len(system.connections)} connections, "
          f"step {system.step:g} s")
    return 0


def cmd_export_ssp(args) -> int:
    from .ssp import export_ssp
    return _export(args, export_ssp)


def cmd_export_container(args) -> int:
    from .container import export_container
    return _export(args, export_container)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m orchestrator",
                                description="Co-simulation of the AUV heading loop: FMUs connected by a "
                                            "system file, stepped by fmpy, logged to MCAP.")
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="build missing FMUs, validate and run a system file")
    run.add_argument("file", help="system file (ssp/*.json)")
    run.add_argument("-o", "--output", help="MCAP log to write (default runs/<name>.mcap)")
    run.add_argument("--stop-time", type=float, help="override the experiment's stop time (s)")
    run.add_argument("--step", type=float, help="override the communication step (s)")
    run.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], help="override the master algorithm")
    run.add_argument("--set", action="append", metavar="COMP.VAR=VALUE",
                     help="set a parameter, e.g. --set controller.lambda=2 (repeatable)")
    run.add_argument("--no-build", action="store_true", help="do not build missing or outdated FMUs")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no warnings")
    run.set_defaults(func=cmd_run)

    val = sub.add_parser("validate", help="check a system file against its FMUs without running it")
    val.add_argument("file")
    val.set_defaults(func=cmd_validate)

    inf = sub.add_parser("info", help="channels, message counts, time range and metadata of a log")
    inf.add_argument("file")
    inf.add_argument("--json", action="store_true")
    inf.set_defaults(func=cmd_info)

    rec = sub.add_parser("recover", help="rebuild a valid MCAP file from a run that was killed")
    rec.add_argument("file")
    rec.add_argument("-o", "--output", required=True)
    rec.set_defaults(func=cmd_recover)

    met = sub.add_parser("metrics", help="settling time, overshoot, IAE, effort, saturation ... of runs")
    met.add_argument("files", nargs="+", metavar="RUN.mcap")
    met.add_argument("--window", metavar="A:B", help="time window in s (default: the whole run)")
    met.add_argument("--json", action="store_true")
    met.set_defaults(func=cmd_metrics)

    plo = sub.add_parser("plot", help="the paper's figures of one or more runs, overlaid per scenario")
    plo.add_argument("files", nargs="+", metavar="RUN.mcap")
    plo.add_argument("-o", "--output", required=True, metavar="DIR")
    plo.set_defaults(func=cmd_plot)

    rep = sub.add_parser("reproduce", help="all scenarios and controllers: figures, metrics, claims")
    rep.add_argument("-o", "--output", default="runs/reproduce", metavar="DIR")
    rep.set_defaults(func=cmd_reproduce)

    ssp = sub.add_parser("export-ssp", help="write the system as an SSP 1.0 archive (runs in libcosim)")
    ssp.add_argument("file")
    ssp.add_argument("-o", "--output", required=True, metavar="SYSTEM.ssp")
    ssp.set_defaults(func=cmd_export_ssp)

    con = sub.add_parser("export-container", help="the whole loop as one FMU (fmu-manipulation-toolbox)")
    con.add_argument("file")
    con.add_argument("-o", "--output", required=True, metavar="LOOP.fmu")
    con.set_defaults(func=cmd_export_container)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    return args.func(args)

