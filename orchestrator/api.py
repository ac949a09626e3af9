"""The Python API: ``simulate`` a system, the one obvious path from a file to data (as FMPy's
``simulate_fmu`` is for one FMU), and ``load``/``check`` for callers that keep a system.

    import orchestrator
    result = orchestrator.simulate("ssp/scenario3.json", parameters={"controller.lambda": 2.0})
    result["plant.psi"], result.time, result.completed

Everything the command line does goes through here.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any, Iterable, Mapping

from .builders import BuildFailed, ensure_fmus
from .master.execution import Execution
from .master.observers import Observer, Progress, Recorder
from .master.result import EXIT_FAILED, EXIT_INTERRUPTED, Result
from .systems import check as _check
from .systems import load as _load
from .systems.model import System

ALL = "all"


def load(path: str | Path) -> System:
    """Read and schema-check a system file (.json, .ssp, .ssd); raises ``InvalidSystem``."""
    return _load(path)


def check(system: System | str | Path, build: bool = False) -> System:
    """The system checked against its FMUs (``InvalidSystem`` if it cannot run), with the model
    descriptions attached so that ``simulate`` does not read them again. ``build`` first builds
    the FMUs a registered builder knows, if they are missing or out of date."""
    if not isinstance(system, System):
        system = _load(system)
    if system.checked:
        return system
    if build:
        try:
            ensure_fmus([c.fmu for c in system.components], announce=lambda text: print(text, file=sys.stderr))
        except BuildFailed as err:
            from .errors import Problems
            problems = Problems(system.path)
            problems.error("components' FMUs", f"{err}; make that folder writable, or build the FMUs "
                                               f"elsewhere and name them in the file")
            problems.raise_if_any()
    return _check(system)[0]


def simulate(system: System | str | Path, *, parameters: Mapping[str, Any] | None = None,
             stop_time: float | None = None, step: float | None = None, algorithm: str | None = None,
             record: str | Iterable[str] | None = ALL, output: str | Path | None = None,
             observers: Iterable[Observer] = (), manipulators=(), progress: bool = False,
             build: bool = True, handle_signals: bool | None = None,
             timeout: float | None = None, output_interval: int | None = None,
             realtime: float | None = None, live: str | int | None = None) -> Result:
    """Run ``system`` (a path or a loaded ``System``) and return its ``Result``.

    parameters  ``{"component.variable": value}`` start values, on top of the file's
    stop_time, step, algorithm   override the experiment ("gauss-seidel" or "jacobi")
    record      "all" (every input, output and local), a list of ``component.variable``, or None
    output      write the log there, as ``python -m orchestrator run`` does: ``.mcap`` (every
                signal, the run's metadata and messages), ``.csv`` or ``.parquet`` (a time column
                and one per signal); the system's ``output.signals`` choose what goes in
    output_interval  keep every k-th step (and the last) in ``output`` and ``record``
    observers, manipulators      more of them (see orchestrator.master)
    progress    a progress bar on stderr
    build       build missing or outdated FMUs that a registered builder knows (unchecked systems)
    handle_signals  SIGINT/SIGTERM stop the run cleanly (default: when called in the main thread)
    timeout     wall seconds: the run stops before the next step with the reason "timeout ..."
    realtime    pace the steps against the wall clock: 1 real time, 10 ten times faster
                (master/pacing.py); ``result.realtime`` says what was achieved
    live        "[HOST:]PORT": a Foxglove WebSocket server streams every logged signal as it is
                computed (localhost unless a host is given; port 0: any free one) and takes
                parameter sets and playback control from its clients (records/live.py)

    Invalid input raises ``InvalidSystem`` before anything runs. A fault during the run does not
    raise: the result says ``completed=False`` with the reason and the CLI's exit code.
    """
    if not isinstance(system, System):
        system = _load(system)
    _check_arguments(system, parameters, algorithm, record, observers, manipulators)
    if realtime is not None and (isinstance(realtime, bool) or not isinstance(realtime, (int, float))
                                 or not math.isfinite(realtime) or not realtime > 0):
        _refuse(system, "realtime", f"{realtime!r}: valid is a real-time factor > 0 (1: real time, 10: ten "
                                    f"times faster), or None")
    address = _live_address(system, live) if live is not None else None
    system = system.with_parameters(parameters or {}).with_experiment(stop=stop_time, step=step,
                                                                       algorithm=algorithm,
                                                                       output_interval=output_interval)
    system = check(system, build=build)
    manipulators = list(manipulators)
    _check_against_fmus(system, record, manipulators)
    watchers: list[Observer] = []
    live_config = None
    if address is not None:
        from .master.steering import steerable
        targets = steerable(system)
        live_config = {"host": address[0], "port": address[1], "steerable": list(targets.values()),
                       "factor": realtime}
    stream = None  # the logger that also feeds the live server
    if output is not None:
        from .records.mcap_logger import McapLogger
        from .records.output import OutputRefused
        from .records.tables import TableWriter, output_format
        path = output_path(system, output)
        try:
            if output_format(path) == ".mcap":
                stream = McapLogger(path, system.flush_interval, system.signals, system.output_interval,
                                    live=live_config)
                watchers.append(stream)
            else:
                watchers.append(TableWriter(path, system.signals, system.output_interval))
        except OutputRefused as err:  # another run holds the log
            _refuse_output(system, err)
    if live_config is not None and stream is None:  # a table or no output: the stream alone
        from .records.mcap_logger import McapLogger
        stream = McapLogger(None, system.flush_interval, system.signals, system.output_interval, live=live_config)
        watchers.append(stream)
    if record:
        watchers.append(Recorder(None if record == ALL else list(record), system.output_interval))
    if progress:
        watchers.append(Progress(enabled=None))
    observers = list(observers)
    if live_config is not None:
        observers += _live_views(system)
    watchers += observers
    if stream is not None:
        for obs in observers:
            obs.publishes_to(stream)
    execution = Execution(system, watchers, manipulators, warnings=system.warnings)
    if realtime is not None or live_config is not None:
        from .master.pacing import Pacer
        from .status import Status
        # last: the step's values are out (log, live stream) before the wait; a live run without a
        # factor goes as fast as it can, and the app may pause it or give it one
        pacer = Pacer(realtime if realtime is not None else math.inf,
                      say=lambda text: execution.log("orchestrator", Status.WARNING, text, execution.t),
                      stop_requested=lambda: execution.stop_request is not None)
        execution.add_observer(pacer)
        if live_config is not None:
            from .master.steering import LiveSteering
            execution.add_manipulator(LiveSteering(stream, {n: t["causality"] for n, t in targets.items()}, pacer,
                                                   say=lambda text: print(text, file=sys.stderr, flush=True)))
    timer = None
    if timeout is not None:
        timer = threading.Timer(timeout, execution.request_stop, (f"{TIMEOUT} after {timeout:g} s of wall time", EXIT_FAILED))
        timer.daemon = True
        timer.start()
    try:
        return _run(execution, handle_signals)
    finally:
        if timer is not None:
            timer.cancel()


TIMEOUT = "timeout"  # how a result's reason starts when the run hit its time limit
ALGORITHMS = ("gauss-seidel", "jacobi")


def _refuse(system: System, where: str, message: str) -> None:
    from .errors import Problems
    problems = Problems(system.path)
    problems.error(where, message)
    problems.raise_if_any()


def _live_views(system) -> list[Observer]:
    """The observers other packages add to a live run (entry-point group ``orchestrator.live_views``:
    a callable (system) -> observers, none where they do not apply; auv_study/live_view.py)."""
    from importlib.metadata import entry_points
    out = []
    for ep in entry_points(group="orchestrator.live_views"):
        try:
            out += list(ep.load()(system))
        except Exception as err:  # a broken plug-in costs its view, said, never the run
            print(f"warning: live view {ep.name}: {type(err).__name__}: {err}", file=sys.stderr)
    return out


def _live_address(system, live) -> tuple[str, int]:
    """``live`` as (host, port), checked: the extra installed, a port in 0..65535 (0: any free
    one), a host and port that can be bound now; else InvalidSystem naming "live"."""
    from .extras import MissingExtra, require
    try:
        require("a live server (--live)", "live", "foxglove")
    except MissingExtra as err:
        _refuse(system, "live", str(err))
    text = str(live)
    host, _, port_text = text.rpartition(":") if ":" in text else ("127.0.0.1", "", text)
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if isinstance(live, bool) or not 0 <= port <= 65535:
        _refuse(system, "live", f"{live!r}: valid is [HOST:]PORT with a port in 0..65535 (0: any free one), "
                                f"e.g. 8765 or 0.0.0.0:8765")
    import socket
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        with socket.socket(infos[0][0], socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind(infos[0][4])
    except OSError as err:
        why = "the port is in use" if getattr(err, "errno", None) == 98 else (err.strerror or str(err))
        _refuse(system, "live", f"{host}:{port}: cannot listen there ({why}); give another [HOST:]PORT, "
                                f"e.g. 0 for any free port")
    return host, port


def _check_arguments(system, parameters, algorithm, record, observers, manipulators) -> None:
    """simulate's arguments, before anything is checked or built: InvalidSystem naming the argument."""
    from .master.manipulators import Manipulator
    if parameters is not None and (not isinstance(parameters, Mapping)
                                   or not all(isinstance(k, str) for k in parameters)):
        _refuse(system, "parameters", f"{type(parameters).__name__} given: valid is a mapping "
                                      "{'component.variable': value}")
    if algorithm is not None and algorithm not in ALGORITHMS:
        _refuse(system, "algorithm", f"{algorithm!r}: valid are {', '.join(map(repr, ALGORITHMS))}")
    if isinstance(record, str) and record != ALL:
        _refuse(system, "record", f"{record!r}: valid are 'all', None or a list of names, e.g. [{record!r}]")
    if record not in (None, ALL) and not isinstance(record, str):
        try:
            names = list(record)
        except TypeError:
            _refuse(system, "record", f"{type(record).__name__} given: valid are 'all', None or a list of names")
        bad = [n for n in names if not isinstance(n, str) or "." not in n]
        if bad:
            _refuse(system, "record", f"{bad[0]!r}: valid are names 'component.variable'")
    for i, obs in enumerate(observers):
        if not isinstance(obs, Observer):
            _refuse(system, f"observers[{i}]", f"{type(obs).__name__} given: valid is an orchestrator.Observer "
                                               "(subclass it and override its hooks)")
    for i, m in enumerate(manipulators):
        if not isinstance(m, Manipulator):
            _refuse(system, f"manipulators[{i}]", f"{type(m).__name__} given: valid is an orchestrator.Manipulator "
                                                  "(subclass it: exposed() and step_commencing())")


def _kind(v) -> str:
    return f"{'an' if v.causality[0] in 'aeiou' else 'a'} {v.causality} {v.type}"


def _check_against_fmus(system: System, record, manipulators) -> None:
    """Recorded names and manipulated inputs against the FMUs' variables."""
    from .systems.model import Endpoint
    variables = {f"{c}.{v.name}": v for c, md in system.descriptions.items() for v in md.modelVariables}
    if record not in (None, ALL):
        for name in record:
            v = variables.get(name)
            if v is None or v.causality not in ("input", "output", "local") or v.type not in ("Real", "Integer", "Boolean"):
                what = "not a variable of the system" if v is None else _kind(v)
                _refuse(system, "record", f"{name!r}: {what}; valid are the Real, Integer and Boolean inputs, "
                                          "outputs and locals (component.variable)")
    for i, m in enumerate(manipulators):
        for ep in m.exposed():
            if not isinstance(ep, (Endpoint, str)):
                _refuse(system, f"manipulators[{i}].exposed()", f"{ep!r}: valid are 'component.variable' names "
                                                                "or orchestrator.Endpoint")
            v = variables.get(str(ep))
            if v is None or v.causality != "input" or v.type != "Real":
                what = "not a variable of the system" if v is None else _kind(v)
                _refuse(system, f"manipulators[{i}]", f"{str(ep)!r}: {what}; a manipulator sets Real inputs")


def output_path(system: System, output) -> Path:
    """``output`` if the log may go there (records/output.py; its format by its extension,
    records/tables.py), else ``InvalidSystem`` saying why."""
    from .records.output import OutputRefused
    from .records.tables import check_log_output
    inputs = [system.path] + [c.fmu for c in system.components]
    try:
        return check_log_output(Path(output), inputs)
    except OutputRefused as err:
        _refuse_output(system, err)


def _refuse_output(system: System, err: Exception) -> None:
    """An output refusal as the InvalidSystem every other refusal is."""
    from .errors import Problems
    problems = Problems(system.path)
    problems.error("output", str(err))
    problems.raise_if_any()


def _run(execution: Execution, handle_signals: bool | None) -> Result:
    if handle_signals is None:
        handle_signals = threading.current_thread() is threading.main_thread()
    if not handle_signals:
        return execution.run()

    def on_signal(signum, frame):
        name = signal.Signals(signum).name
        code = EXIT_INTERRUPTED if signum == signal.SIGINT else EXIT_FAILED
        if execution.stop_request is not None:
            # A second signal while one FMU step goes on: leave at once. The log writer sees its
            # input end and finishes the file, which stays under its private .partial name.
            os.write(2, f"{name} again: stopping at once; the log stays as a .partial file\n".encode())
            from .lifecycle import leave
            leave(code)
        execution.request_stop(f"{name} received", code)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return execution.run()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
