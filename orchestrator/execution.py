"""One run of a system: instantiate, initialize per FMI 2.0, step to the end, always clean up.

The one obvious path, as in FMPy's simulate_fmu:

    system = load(path); mds, _ = check(system)
    result = simulate(system, mds, logger=McapLogger(...))

A fault (an FMU returning error or fatal, an exception, a stop request from a signal) ends the
loop; the log keeps every step before it plus a /log message naming the component, the time and
the status, and the MCAP file is finished properly in any case.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from .algorithm import ALGORITHMS, Plan, stepping_order
from .errors import RunFailed
from .manipulators import ScheduledEvents
from .slave import FmiCallFailed, Slave, extract_all
from .system import System

WARNING = 1


@dataclass
class Result:
    steps: int
    end_time: float
    wall_time: float
    completed: bool
    reason: str = ""
    exit_code: int = 0
    messages: int = 0
    simulated: float = 0.0

    @property
    def real_time_factor(self) -> float:
        return self.simulated / self.wall_time if self.wall_time > 0 else float("inf")


class StopRequested(Exception):
    """Raised by a stop hook (SIGINT, SIGTERM) between two steps."""

    def __init__(self, reason: str, exit_code: int):
        super().__init__(reason)
        self.exit_code = exit_code


class Execution:
    """Slaves, their stepping algorithm, the observers; ``run`` goes from start to stop."""

    def __init__(self, system: System, mds: dict, logger=None, progress=None,
                 overrides: dict | None = None):
        self.system = system
        self.mds = mds
        self.logger = logger
        self.progress = progress
        self.overrides = overrides or {}
        self.slaves: dict[str, Slave] = {}
        self.algorithm = None
        self.events = None
        self.stop_reason: StopRequested | None = None
        self.t = system.start  # the communication point being worked on
        self.timings: dict[str, float] = {}  # wall seconds of set-up, the step loop, clean-up
        self.log_error = ""
        self._tmp = tempfile.TemporaryDirectory(prefix="orchestrator_")

    # --- logging from FMUs and from the master ----------------------------------------------
    def log(self, component: str, status: int, message: str, t: float) -> None:
        if self.logger is not None:
            self.logger.log(component, status, message, t)

    def fmu_log(self, component: str, status: int, message: str) -> None:
        """An FMU's log message, stamped with the start of the step in progress."""
        self.log(component, status, message, self.t)

    def request_stop(self, reason: str, exit_code: int) -> None:
        """Called from a signal handler: the loop stops before the next step."""
        self.stop_reason = StopRequested(reason, exit_code)

    # --- the run ----------------------------------------------------------------------------
    def instantiate(self) -> None:
        system = self.system
        dirs = extract_all([c.fmu for c in system.components], Path(self._tmp.name))
        for comp in system.components:
            self.slaves[comp.name] = Slave(comp.name, comp.fmu, self.mds[comp.name], dirs[comp.fmu], self.fmu_log)
        if self.logger is None:  # nobody records: read only what the connections carry
            for name, slave in self.slaves.items():
                slave.read_only([c.start.variable for c in system.connections if c.start.component == name])
        plan = Plan(system, self.slaves)
        order = stepping_order(system)
        self.algorithm = ALGORITHMS[system.algorithm](plan, order)
        self.events = ScheduledEvents(system.events, plan)

    def initialize(self) -> None:
        """Parameters and start values, initialization mode, outputs along the connections."""
        s = self.system
        for comp in s.components:
            slave = self.slaves[comp.name]
            slave.setup(s.start, s.stop)
            slave.set_start_values(comp.parameters)
        for name, slave in self.algorithm.sequence:
            slave.call("fmi2EnterInitializationMode", time=s.start)
        self.algorithm.propagate(s.start)
        for name, slave in self.algorithm.sequence:
            slave.call("fmi2ExitInitializationMode", time=s.start)
        self.algorithm.propagate(s.start)

    def run(self) -> Result:
        s = self.system
        n = s.steps
        wall0 = time.perf_counter()
        k = 0
        result = Result(0, s.start, 0.0, False)
        try:
            self.instantiate()
            if self.logger is not None:
                self.logger.started(self)
            self.initialize()
            if self.logger is not None:
                for name, slave in self.slaves.items():
                    self.logger.parameters(name, slave.parameter_values())
            algorithm, events, logger, progress = self.algorithm, self.events, self.logger, self.progress
            events.apply(s.start)
            if logger is not None:
                logger.stepped(s.start)
            h, t0 = s.step, s.start
            loop_start = time.perf_counter()
            self.timings["setup"] = loop_start - wall0
            for k in range(n):
                if self.stop_reason is not None:
                    raise self.stop_reason
                self.t = t = t0 + k * h  # no accumulated round-off in the communication points
                algorithm.step(t, h)
                t_next = t0 + (k + 1) * h
                if logger is not None:
                    logger.stepped(t_next)
                if events:
                    for ev in events.apply(t_next):
                        self.log("orchestrator", WARNING, f"event: {ev.target} = {ev.value!r} from t = {ev.at:g} s", t_next)
                if progress is not None:
                    progress.stepped(k + 1)
            self.timings["loop"] = time.perf_counter() - loop_start
            result = Result(n, s.stop, 0.0, True)
        except StopRequested as stop:
            t = s.start + k * s.step
            self.log("orchestrator", 3, f"run stopped at t = {t:g} s: {stop}", t)
            result = Result(k, t, 0.0, False, str(stop), stop.exit_code)
        except FmiCallFailed as err:
            self.log(err.component, err.status, f"{err} (simulation stopped)", err.time)
            result = Result(k, err.time, 0.0, False, str(err), 1)
        except RunFailed as err:
            t = s.start + k * s.step
            self.log("orchestrator", 4, f"{err} (simulation stopped)", t)
            result = Result(k, t, 0.0, False, str(err), 1)
        except Exception as err:  # a bug or an unexpected library error: still keep the log
            t = s.start + k * s.step
            self.log("orchestrator", 4, f"{type(err).__name__}: {err} (simulation stopped)", t)
            result = Result(k, t, 0.0, False, f"{type(err).__name__}: {err}", 1)
        finally:
            close_start = time.perf_counter()
            self.close(terminate=result.completed)
            self.timings["finish"] = time.perf_counter() - close_start
            if self.progress is not None:
                self.progress.close()
        if self.log_error and result.completed:
            result = Result(result.steps, result.end_time, 0.0, False, self.log_error, 1)
        result.wall_time = time.perf_counter() - wall0
        result.simulated = result.end_time - s.start
        result.messages = self.logger.messages if self.logger is not None else 0
        return result

    def close(self, terminate: bool) -> None:
        for slave in self.slaves.values():
            try:
                slave.close(terminate)
            except Exception as err:
                self.log(slave.name, 3, f"clean-up failed: {err}", self.t)
        if self.logger is not None:
            try:
                self.logger.close()
            except RunFailed as err:
                self.log_error = str(err)
        self._tmp.cleanup()


def simulate(system: System, mds: dict, logger=None, progress=None, overrides=None) -> Result:
    return Execution(system, mds, logger, progress, overrides).run()
