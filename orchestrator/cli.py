"""Command line: ``python -m orchestrator COMMAND ...`` (run ``--help`` for each command).

A thin layer over the API (api.py): each command parses its arguments, calls the functions a
script would call, and turns their outcome into messages and an exit code.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .api import check, load, simulate
from .cli_args import finite_float, positive_factor, positive_int, print_problems
from .errors import InvalidSystem, Problems
from .master.result import EXIT_FAILED, EXIT_INVALID
from .systems import parse_assignment


def _system(args, build: bool):
    """The system file with the command line's changes, checked (``InvalidSystem`` if not valid)."""
    system = load(args.file)
    problems = Problems(system.path)
    # One FMU alone: its variables go by their own names (VAR=V), as in fmpy
    own = f"{system.components[0].name}." if system.single_fmu else ""
    parameters = {}
    for text in getattr(args, "set", None) or []:
        try:
            target, value = parse_assignment(text, single=bool(own))
        except ValueError as err:
            problems.error("--set", str(err))
            continue
        parameters[own + target] = value
    signals = getattr(args, "signals", None)
    if signals:
        signals = [own + s for s in signals]
        bad = [s for s in signals if "." not in s]
        if bad:
            problems.error("--signals", f"{bad[0]!r}: valid are component.variable or component.*")
    problems.raise_if_any()
    system = system.with_parameters(parameters).with_experiment(
        stop=getattr(args, "stop_time", None), step=getattr(args, "step", None),
        algorithm=getattr(args, "algorithm", None), output=getattr(args, "output", None),
        max_steps=getattr(args, "max_steps", None), signals=signals or None,
        output_interval=getattr(args, "output_interval", None))
    return check(system, build=build)


def cmd_validate(args) -> int:
    try:
        system = _system(args, build=False)
    except InvalidSystem as err:
        print_problems(err.problems)
        return EXIT_INVALID
    for line in system.warnings:
        print(f"warning: {line}", file=sys.stderr)
    if system.mcap is not None and _refused_log(system.mcap, [system.path] + [c.fmu for c in system.components]):
        return EXIT_INVALID  # the file's own output.mcap: where run would fail
    print(f"{args.file}: valid: {len(system.components)} components, {len(system.connections)} connections, "
          f"{system.steps} steps of {system.step:g} s ({system.algorithm})")
    return 0


def _paced(realtime: dict) -> str:
    """The summary's words on a paced run: asked, achieved, and the slowest window if it fell behind."""
    achieved = realtime["achieved"]
    text = f"; paced at {realtime['asked']:g}x, achieved {achieved:.3f}x" if achieved else ""
    if realtime["slowest_window"] is not None:
        behind = "" if realtime["kept_up"] else "could not keep up: "
        text += f" ({behind}{realtime['slowest_window']:.3g}x over its slowest 2 s)"
    return text


def _steering_of(path: str) -> list | None:
    """[SteeringReplay] of a steered run's log, or None after saying why it cannot be read."""
    from .master.steering import SteeringReplay
    try:
        replay = SteeringReplay.from_mcap(Path(path))
    except Exception as err:
        print(f"error: --replay-steering {path}: cannot read its /steering channel ({type(err).__name__}: {err})",
              file=sys.stderr)
        return None
    if not replay.pending:
        print(f"warning: --replay-steering {path}: the log records no change (no /steering messages)",
              file=sys.stderr)
    return [replay]


def cmd_run(args) -> int:
    try:
        system = _system(args, build=not args.no_build)
    except InvalidSystem as err:
        print_problems(err.problems)
        return EXIT_INVALID
    if not args.quiet:
        for line in system.warnings:
            print(f"warning: {line}", file=sys.stderr)
    out = system.output_path()
    try:
        from .api import _live_address, output_path
        output_path(system, out)
        if getattr(args, "live", None) is not None:
            _live_address(system, args.live)  # refused before a word about the log it would replace
        if Path(out).is_file() and not args.quiet:
            print(f"replacing the log {out}", file=sys.stderr)
        replay = []
        if getattr(args, "replay_steering", None):
            replay = _steering_of(args.replay_steering)
            if replay is None:
                return EXIT_INVALID
        result = simulate(system, record=None, output=out, progress=not args.quiet, handle_signals=True,
                          realtime=getattr(args, "realtime", None), live=getattr(args, "live", None),
                          manipulators=replay)
    except InvalidSystem as err:
        print_problems(err.problems)
        return EXIT_INVALID
    summary = (f"{system.name}: {result.steps} steps, {result.simulated:.2f} s simulated in "
               f"{result.wall_time:.2f} s wall ({result.real_time_factor:.1f}x real time)"
               + (f", {result.messages} messages -> {out}" if Path(out).suffix.lower() == ".mcap" else f" -> {out}"))
    if result.realtime:
        summary += _paced(result.realtime)
    warned, last = {}, {}
    for _, component, status, text in result.log:
        if status == 1 and component != "orchestrator":
            warned[component] = warned.get(component, 0) + 1
            last[component] = text
    if warned:
        # the count of messages, and each component's last one: a summary it logs at the end (the
        # allocator's "the QP was not solved in N steps") is the line a user needs
        summary += "; warnings in /log: " + ", ".join(f"{c} {n}" for c, n in warned.items())
        summary += "".join(f"\n  last warning of {c}: {last[c][:300]}" for c in warned)
    if result.completed:
        print(summary)
        if not args.quiet:
            from .next_steps import line
            hint = line(system, Path(out))
            if hint:
                print(hint, file=sys.stderr)
        return 0
    print(f"failed: {result.reason}", file=sys.stderr)
    print(summary, file=sys.stderr)
    return result.exit_code or EXIT_FAILED


def cmd_info(args) -> int:
    from .records.logs import info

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


def _refused_log(path, inputs=()) -> bool:
    """Print why ``path`` cannot be a log of the format its extension names, and say so."""
    from .records.output import OutputRefused
    from .records.tables import check_log_output
    try:
        check_log_output(Path(path), inputs)
        return False
    except OutputRefused as err:
        print(f"error: {err}", file=sys.stderr)
        return True


def cmd_convert(args) -> int:
    from .records.tables import read_mcap_table, write_table
    if _refused_log(args.output, [args.file]):
        return EXIT_INVALID
    if Path(args.output).suffix.lower() == ".mcap":
        print(f"error: {args.output}: convert writes .csv or .parquet (the log is MCAP already)", file=sys.stderr)
        return EXIT_INVALID
    try:
        time, signals, units = read_mcap_table(Path(args.file), args.signals)
    except KeyError as err:
        print(f"error: --signals: {err.args[0]}", file=sys.stderr)
        return EXIT_INVALID
    except Exception as err:
        print(f"error: {args.file}: cannot read as a finished MCAP log ({type(err).__name__}: {err}); if the "
              f"run was killed, `python -m orchestrator recover {args.file} -o FIXED.mcap` first", file=sys.stderr)
        return EXIT_INVALID
    try:
        write_table(Path(args.output), time, signals, units)
    except OSError as err:
        print(f"failed: cannot write {args.output}: {err}", file=sys.stderr)
        return EXIT_FAILED
    print(f"{args.output}: {len(time)} rows, time and {len(signals)} signals")
    return 0


def _refused_output(path, inputs=(), kind="an MCAP log", magic=b"\x89MCAP0\r\n") -> bool:
    """Print why ``path`` cannot be an output (records/output.py) and say so."""
    from .records.output import OutputRefused, check_output
    try:
        check_output(Path(path), inputs, kind, magic)
        return False
    except OutputRefused as err:
        print(f"error: {err}", file=sys.stderr)
        return True


def cmd_recover(args) -> int:
    from .records.logs import recover

    if _refused_output(args.output, [args.file]):
        return EXIT_INVALID
    try:
        r = recover(Path(args.file), Path(args.output))
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    print(f"{args.output}: recovered {r['messages']} messages on {r['channels']} channels, "
          f"up to t = {r['last_time_s']:g} s" + (f" (the tail was cut: {r['tail']})" if r["tail"] else ""))
    return 0


def _export(args, export) -> int:
    import tempfile
    try:
        system = check(load(args.file), build=True)
        if _refused_output(args.output, [system.path] + [c.fmu for c in system.components],
                           "a zip archive (.ssp, .fmu)", b"PK"):
            return EXIT_INVALID
        with tempfile.TemporaryDirectory(prefix="orchestrator_export_") as tmp:
            if args.self_contained:
                from dataclasses import replace
                from .builders import self_contained_copies
                try:
                    copies = self_contained_copies([c.fmu for c in system.components], Path(tmp))
                except (ValueError, SystemExit) as err:
                    print(f"error: {err}", file=sys.stderr)
                    return EXIT_INVALID
                system = check(system._derived(components=[replace(c, fmu=copies[c.fmu]) for c in system.components],
                                               descriptions=None))
            out = export(system, system.descriptions, Path(args.output))
    except InvalidSystem as err:
        print_problems(err.problems)
        return EXIT_INVALID
    except (RuntimeError, OSError) as err:  # e.g. a full disk: one line, exit 1
        print(f"failed: cannot write {args.output}: {err}", file=sys.stderr)
        return EXIT_FAILED
    print(f"wrote {out}: {len(system.components)} components, {len(system.connections)} connections, "
          f"step {system.step:g} s")
    return 0


def cmd_export_ssp(args) -> int:
    from .systems.ssp import export_ssp
    return _export(args, export_ssp)


def cmd_export_container(args) -> int:
    from .export.container import export_container
    return _export(args, export_container)


class PrintVersion(argparse.Action):
    """--version: one line, unwrapped, then exit 0 (argparse's own wraps it at the terminal width)."""
    name = "orchestrator"

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_line().replace("orchestrator", self.name, 1))
        parser.exit()


def version_line() -> str:
    """One line: this package's version and those of what it runs on."""
    from . import __version__, provenance
    v = provenance.tool_versions()
    project = provenance.distribution()
    return (f"orchestrator {__version__} ({project} {v[project]}); Python {v['python']}; "
            + "; ".join(f"{k} {value}" for k, value in v.items() if k not in (project, "python")))


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m orchestrator",
                                description="Fixed-step co-simulation: FMUs connected by a system file, "
                                            "stepped by fmpy, logged to MCAP.")
    p.add_argument("--version", action=PrintVersion, nargs=0,
                   help="the versions of this package, Python, and what its runs depend on")
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="build missing FMUs, validate and run a system file, or one FMU alone")
    run.add_argument("file", help="system file (ssp/*.json, .ssp, .ssd), or one FMU (X.fmu) to run alone with its "
                                  "inputs held at their start values or --set ones")
    run.add_argument("-o", "--output", metavar="OUT.mcap|OUT.csv|OUT.parquet",
                     help="the log to write, its format by its extension (default runs/<name>.mcap)")
    run.add_argument("--stop-time", type=finite_float, help="override the experiment's stop time (s)")
    run.add_argument("--step", type=finite_float, help="override the communication step (s)")
    run.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], help="override the master algorithm")
    run.add_argument("--set", action="append", metavar="COMP.VAR=VALUE",
                     help="set a parameter or an input's start value, e.g. --set controller.lambda=2 "
                          "(repeatable; for one FMU alone: VAR=VALUE)")
    run.add_argument("--signals", nargs="+", metavar="COMP.VAR",
                     help="log only these (COMP.* for all of a component; for one FMU alone: VAR)")
    run.add_argument("--output-interval", type=positive_int, metavar="K",
                     help="log every K-th communication step and the last (default 1: every step)")
    run.add_argument("--no-build", action="store_true", help="do not build missing or outdated FMUs")
    run.add_argument("--max-steps", type=positive_int, help="raise the step budget (default 10,000,000 steps)")
    run.add_argument("--realtime", type=positive_factor, nargs="?", const=1.0, metavar="FACTOR",
                     help="pace the steps against the wall clock: 1 (the default) real time, 10 ten times faster")
    run.add_argument("--live", nargs="?", const="8765", metavar="[HOST:]PORT",
                     help="stream the run to a Foxglove WebSocket server (default port 8765, localhost unless a "
                          "host is given; 0: any free port) and take parameter sets and pause/play from the app")
    run.add_argument("--replay-steering", metavar="STEERED.mcap",
                     help="apply the changes a steered run recorded on its /steering channel, at the same times")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no warnings")
    run.set_defaults(func=cmd_run)

    val = sub.add_parser("validate", help="check a system file against its FMUs without running it")
    val.add_argument("file", help="system file (.json, .ssp, .ssd)")
    val.set_defaults(func=cmd_validate)

    inf = sub.add_parser("info", help="channels, message counts, time range and metadata of a log")
    inf.add_argument("file", help="an MCAP log (RUN.mcap)")
    inf.add_argument("--json", action="store_true", help="print the summary as JSON")
    inf.set_defaults(func=cmd_info)

    rec = sub.add_parser("recover", help="rebuild a valid MCAP file from a run that was killed")
    rec.add_argument("file", help="the killed run's log (RUN.mcap.<pid>.partial)")
    rec.add_argument("-o", "--output", required=True, metavar="FIXED.mcap", help="the finished log to write")
    rec.set_defaults(func=cmd_recover)

    cnv = sub.add_parser("convert", help="an MCAP log as a CSV or Parquet table (time and one column per signal)")
    cnv.add_argument("file", help="a finished MCAP log (RUN.mcap)")
    cnv.add_argument("-o", "--output", required=True, metavar="RUN.csv|RUN.parquet", help="the table to write")
    cnv.add_argument("--signals", nargs="+", metavar="COMP.VAR", help="only these columns (COMP.* for a component's)")
    cnv.set_defaults(func=cmd_convert)

    ssp = sub.add_parser("export-ssp", help="write the system as an SSP 1.0 archive (runs in libcosim)")
    ssp.add_argument("file", help="system file (ssp/*.json)")
    ssp.add_argument("-o", "--output", required=True, metavar="SYSTEM.ssp", help="the archive to write")
    ssp.add_argument("--self-contained", action="store_true",
                     help="its FMUs built anew with their own Python runtime, by the builder that knows them")
    ssp.set_defaults(func=cmd_export_ssp)

    con = sub.add_parser("export-container", help="the whole loop as one FMU (fmu-manipulation-toolbox)")
    con.add_argument("file", help="system file (ssp/*.json)")
    con.add_argument("-o", "--output", required=True, metavar="LOOP.fmu", help="the container FMU to write")
    con.add_argument("--self-contained", action="store_true",
                     help="the FMUs inside built anew with their own Python runtime, by the builder that knows them")
    con.set_defaults(func=cmd_export_container)

    from .campaign_cli import add_parser
    add_parser(sub)

    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    from .extras import MissingExtra
    try:
        return args.func(args)
    except MissingExtra as err:  # a command of an extra the install lacks: one line naming it
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    except BrokenPipeError:  # `... | head`: the reader left; so do we, quietly
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0

