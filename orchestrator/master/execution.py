"""One run of a checked system: instantiate, initialize per FMI 2.0, step to the end, always
clean up, and tell the observers.

A fault (an FMU returning error or fatal, an exception, a stop request from a signal) ends the
loop; the observers are told of it through a ``/log``-style message naming the component, the
time and the status, and ``finished`` with the failed ``Result``, so that the MCAP log keeps
every step before it and is finished properly in any case.
"""
from __future__ import annotations

import time

from ..errors import InvalidSystem, RunFailed
from ..status import Status
from ..systems.model import System
from .algorithm import ALGORITHMS, InputModifiers, plan, stepping_order
from .manipulators import Manipulator, ScheduledEvents
from .observers import ComponentView, Observable, Observer
from .result import Result
from .slave import FmiCallFailed, Slave, ValueBlocks, unpacked


class StopRequested(RunFailed):
    """Raised by a stop request (SIGINT, SIGTERM) between two steps."""

    def __init__(self, reason: str, exit_code: int):
        super().__init__(reason)
        self.exit_code = exit_code


class Execution:
    """Slaves, their stepping algorithm, observers and manipulators; ``run`` goes from start to stop."""

    def __init__(self, system: System, observers=(), manipulators=(), warnings=()):
        if not system.checked:
            raise ValueError("Execution needs a checked system: orchestrator.check(system) first")
        self.system = system
        self.observers: list[Observer] = list(observers)
        self.manipulators: list[Manipulator] = list(manipulators)
        if system.events:
            self.manipulators.append(ScheduledEvents(system.events))
        self.warnings = list(warnings)  # from the checks: logged at the start
        self.slaves: dict[str, Slave] = {}
        self.algorithm = None
        self.inputs: InputModifiers | None = None
        self.stop_request: StopRequested | None = None
        self.t = system.start  # the communication point being worked on
        self.timings: dict[str, float] = {}  # wall seconds of set-up, the step loop, clean-up
        self.log_records: list[tuple[float, str, int, str]] = []
        self._failed_loggers: list[Observer] = []

    def add_observer(self, observer: Observer) -> None:
        self.observers.append(observer)

    def add_manipulator(self, manipulator: Manipulator) -> None:
        self.manipulators.append(manipulator)

    # --- logging from FMUs and from the master ----------------------------------------------
    def log(self, component: str, status: int, message: str, t: float) -> None:
        self.log_records.append((t, component, int(status), message))
        for obs in self.observers:
            try:
                obs.logged(component, status, message, t)
            except Exception:  # an observer that fails here must not hide the message from the others
                if obs not in self._failed_loggers:
                    self._failed_loggers.append(obs)

    def _tell(self, hook: str, run: Observable) -> None:
        """Every observer's ``started`` or ``initialized``; one that raises ends the run, named."""
        for obs in self.observers:
            try:
                getattr(obs, hook)(run)
            except (RunFailed, InvalidSystem):
                raise
            except Exception as err:
                raise RunFailed(f"observer {type(obs).__name__}.{hook} raised {type(err).__name__}: {err}") from err

    def fmu_log(self, component: str, status: int, message: str) -> None:
        """An FMU's log message, stamped with the start of the step in progress."""
        self.log(component, status, message, self.t)

    def request_stop(self, reason: str, exit_code: int) -> None:
        """Safe from a signal handler: the loop stops before the next step."""
        self.stop_request = StopRequested(reason, exit_code)

    # --- the run ----------------------------------------------------------------------------
    def _instantiate(self) -> Observable:
        system = self.system
        for comp in system.components:
            self.slaves[comp.name] = Slave(comp.name, comp.fmu, system.descriptions[comp.name],
                                           unpacked(comp.fmu), self.fmu_log)
        wanted = [obs.signals() for obs in self.observers]
        if all(w is not None for w in wanted):  # nobody reads everything: read what is asked for
            asked = set().union(*wanted)
            for name, slave in self.slaves.items():
                slave.read_only({c.start.variable for c in system.connections if c.start.component == name}
                                | {s.split(".", 1)[1] for s in asked if s.split(".", 1)[0] == name})
        self.blocks = ValueBlocks(list(self.slaves.values()))  # before plan(): it points at the arrays
        exposed = [ep for m in self.manipulators for ep in m.exposed()]
        steps = plan(system, self.slaves, exposed)
        order = stepping_order(system)
        self.algorithm = ALGORITHMS[system.algorithm](steps, order)
        self.inputs = InputModifiers(steps, self.algorithm.inputs_changed)
        return Observable(system, self.algorithm.name, order, system.steps,
                          {name: ComponentView(slave, self.blocks) for name, slave in self.slaves.items()},
                          self.blocks)

    def _initialize(self) -> None:
        """Parameters and start values, initialization mode, outputs along the connections."""
        s = self.system
        for comp in s.components:
            slave = self.slaves[comp.name]
            slave.setup(s.start, s.stop)
            slave.set_start_values(comp.parameters)
        for c in self.algorithm.sequence:
            c.slave.call("enterInitializationMode", time=s.start)
        self.algorithm.propagate(s.start)
        for c in self.algorithm.sequence:
            c.slave.call("exitInitializationMode", time=s.start)
        self.algorithm.propagate(s.start)

    def _manipulate(self, t: float) -> None:
        for m in self.manipulators:
            m.step_commencing(t, self.inputs, lambda text: self.log("orchestrator", Status.WARNING, text, t))

    def run(self) -> Result:
        s = self.system
        n, h, t0 = s.steps, s.step, s.start
        wall0 = time.perf_counter()
        k = 0
        result = Result(completed=False, steps=0, end_time=t0)
        observers = self.observers
        try:
            for warning in self.warnings:
                self.log("orchestrator", Status.WARNING, warning, t0)
            run = self._instantiate()
            self._tell("started", run)
            self._initialize()
            self._tell("initialized", run)
            for obs in observers:
                obs.stepped(0, t0)
            step, manipulate = self.algorithm.step, (self._manipulate if self.manipulators else None)
            stepped = [obs.stepped for obs in observers]
            loop_start = time.perf_counter()
            self.timings["setup"] = loop_start - wall0
            for k in range(n):
                if self.stop_request is not None:
                    raise self.stop_request
                self.t = t = t0 + k * h  # no accumulated round-off in the communication points
                if manipulate is not None:
                    manipulate(t)
                step(t, h)
                t_next = t0 + (k + 1) * h
                for tell in stepped:
                    tell(k + 1, t_next)
            k = n
            self.timings["loop"] = time.perf_counter() - loop_start
            result = Result(completed=True, steps=n, end_time=s.stop)
        except Exception as err:  # every fault ends here; the log keeps it and the steps before it
            result = self._fault(err, k)
        finally:
            close_start = time.perf_counter()
            self._close(result)
            self.timings["finish"] = time.perf_counter() - close_start
        result.wall_time = time.perf_counter() - wall0
        result.simulated = result.end_time - s.start
        result.timings = dict(self.timings)
        return result

    def _fault(self, err: Exception, k: int) -> Result:
        """The failed Result of ``err`` after ``k`` steps, logged as the component that caused it."""
        t = self.system.start + k * self.system.step
        if isinstance(err, StopRequested):
            component, status, at, exit_code = "orchestrator", Status.ERROR, t, err.exit_code
            message, reason = f"run stopped at t = {t:g} s: {err}", str(err)
        elif isinstance(err, FmiCallFailed):
            component, status, at, exit_code = err.component, err.status, err.time, 1
            message, reason = f"{err} (simulation stopped)", str(err)
            why = self._last_error_of(err.component)
            if why:
                reason = f"{reason}: {why}"
        else:
            known = isinstance(err, RunFailed)
            component, status, at, exit_code = "orchestrator", Status.FATAL, t, 1
            reason = str(err) if known else f"{type(err).__name__}: {err}"
            why = self._last_error_of(getattr(err, "component", "")) if known else ""
            if why:  # the FMU's own words, on the terminal too (not only in the MCAP /log)
                reason = f"{reason}: {why}"
            message = f"{reason} (simulation stopped)"
        self.log(component, status, message, at)
        return Result(completed=False, steps=k, end_time=at, reason=reason, exit_code=exit_code)

    def _last_error_of(self, component: str) -> str:
        """The FMU's own words for its last error, if it logged any."""
        for _, comp, status, text in reversed(self.log_records):
            if comp == component and status >= Status.ERROR:
                return text
        return ""

    def _close(self, result: Result) -> None:
        for slave in self.slaves.values():
            try:
                slave.close(terminate=result.completed)
            except Exception as err:
                self.log(slave.name, Status.ERROR, f"clean-up failed: {err}", self.t)
        result.log = list(self.log_records)
        for obs in self.observers:
            try:
                obs.finished(result)
            except RunFailed as err:  # e.g. the log writer failed: the run's record is not whole
                if result.completed or "log writer" not in result.reason:
                    result.fail(str(err))
            except Exception as err:  # an observer of the caller's: the run's own reason stays first
                message = f"observer {type(obs).__name__}.finished raised {type(err).__name__}: {err}"
                if result.completed:
                    result.fail(message)
                else:
                    result.reason += f"; {message}"
