"""One FMU instance as the master sees it: names resolved to value references once, values moved
through preallocated ctypes arrays, every FMI status checked.

Set-up and tear-down go through fmpy's public ``FMU2Slave`` methods. The stepping loop calls the
loaded C functions directly (``FMU2Slave._functions``, fmpy's private table): fmpy's public
``fmi2DoStep``/``getReal``/``setReal`` add a Python wrapper and build ctypes arrays on every call,
which cost about a third of the loop. Tested with fmpy 0.3.32 (pinned in pyproject.toml); when the
table is missing, the public methods are used, slower but the same.
"""
from __future__ import annotations

import ctypes
import sys
import tempfile
import shutil
import atexit
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import calloc, free
from fmpy import freeLibrary as _free_library
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2Integer, fmi2Real, fmi2ValueReference)

from ..errors import RunFailed
from ..status import Status
from ..systems.archives import unpack
from ..workdirs import WORKDIR_PREFIX, hold, remove_folders_of_ended_processes

RECORDABLE_CAUSALITIES = ("input", "output", "local")  # parameters are read once, after initialization
VALUE_TYPES = ("Real", "Integer", "Boolean")


class FmiCallFailed(RunFailed):
    """An FMI call returned worse than a warning; names the component, the call and the time."""

    def __init__(self, component: str, function: str, status: int, time: float):
        self.component, self.function, self.status, self.time = component, function, status, time
        super().__init__(f"{component}: {function} returned {Status.name_of(status)} at t = {time:g} s")


@dataclass(frozen=True)
class Variable:
    name: str
    type: str
    vr: int
    causality: str
    unit: str | None
    description: str


@dataclass(frozen=True)
class Read:
    """One fmi2Get* call of the loop: all variables of one type, into ``values``."""
    function: object
    refs: object
    count: int
    values: object
    fmi_name: str


_variables: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def variables_of(md) -> dict[str, Variable]:
    """The variables of a model description by name, made once per description (a system's
    checked descriptions serve all its runs; nothing changes them)."""
    found = _variables.get(md)
    if found is None:
        found = _variables[md] = {v.name: Variable(v.name, v.type, v.valueReference, v.causality, v.unit,
                                                   v.description or "") for v in md.modelVariables}
    return found


class FMU2SlaveCached(FMU2Slave):
    """fmpy's FMU2Slave with each FMU library loaded once per process, its FMI functions ready.

    fmpy loads the library anew for every instance (a new ctypes CDLL, whose 35 functions are
    looked up and given their argument and result types from the Python methods' signatures, about
    4 ms an FMU, a quarter of a short campaign case) and unloads it at freeInstance. Here the first
    instance of a library keeps it and its functions, ready, for the process; a later instance of
    the same library takes them (fmpy's own load is undone at once: dlclose, so the loader's count
    stays at one). A library unpacked once per file version (``unpacked``) is so loaded once, as
    pythonfmu's is anyway (never unloaded); FMI 2.0 FMUs are made to be instantiated many times in
    one process. Any surprise (another fmpy) falls back to fmpy's own loading. (The name must
    start with "FMU2": fmpy picks the FMI version's function prefix by the class's name.)
    """
    _libraries: dict = {}   # library path -> (CDLL, {FMI function name: its ready function})

    def _loadFunctions(self) -> None:
        path = getattr(self.dll, "_name", None)
        kept = FMU2SlaveCached._libraries.get(path)
        if kept is not None:
            fresh, (self.dll, functions) = self.dll, kept
            _free_library(fresh._handle)  # the loader's count back to the kept load's one
            self._functions.update(functions)
            return
        super()._loadFunctions()
        if path is not None:
            FMU2SlaveCached._libraries[path] = (self.dll, dict(self._functions))

    def freeLibrary(self) -> None:
        if FMU2SlaveCached._libraries.get(getattr(self.dll, "_name", None), (None,))[0] is not self.dll:
            super().freeLibrary()  # not a kept library: fmpy's unload


class Slave:
    """An instantiated FMU. ``values[type]`` hold the last values read of the ``read_variables``."""

    def __init__(self, name: str, fmu: Path, md, unzipdir: str, log):
        self.name = name
        self.fmu_path = fmu
        self.md = md
        self._log = log  # log(component, fmi_status, text): the execution adds the time
        self.variables = variables_of(md)
        self.read_all()
        self.input_refs = self.input_values = None
        self.n_inputs = 0

        def logger(env, instance, status, category, message):
            self._log(self.name, status, (message or b"").decode(errors="replace"))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2SlaveCached(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        try:
            self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks)
        except Exception:
            failed = RunFailed(f"{name}: fmi2Instantiate failed for {fmu}")
            failed.component = name  # the run's fault names the FMU's own last error with it
            raise failed from None
        self.instantiated = True
        self.component = self.fmu.component
        raw = getattr(self.fmu, "_functions", None)
        if raw is not None:
            self._get = {"Real": raw["fmi2GetReal"], "Integer": raw["fmi2GetInteger"],
                         "Boolean": raw["fmi2GetBoolean"]}
            self.set_real, self.do_step = raw["fmi2SetReal"], raw["fmi2DoStep"]
        else:  # an fmpy without the table: its public functions (they raise instead of returning)
            self._get = {t: _status_of(getattr(self.fmu, f"fmi2Get{t}")) for t in VALUE_TYPES}
            self.set_real, self.do_step = _status_of(self.fmu.fmi2SetReal), _status_of(self.fmu.fmi2DoStep)

    # --- what is read every step ----------------------------------------------------------------
    def read_all(self) -> None:
        """Read every Real, Integer and Boolean input, output and local each step."""
        self._choose([v for v in self.variables.values() if v.causality in RECORDABLE_CAUSALITIES])

    def read_only(self, names) -> None:
        """Read just these variables each step (the rest is of interest to nobody)."""
        wanted = set(names)
        self._choose([v for v in self.variables.values()
                      if v.name in wanted and v.causality in RECORDABLE_CAUSALITIES])

    def _choose(self, chosen: list[Variable]) -> None:
        self.read_variables = {t: [v for v in chosen if v.type == t] for t in VALUE_TYPES}
        self.refs, self.values = {}, {}
        for t, ctype in zip(VALUE_TYPES, (fmi2Real, fmi2Integer, fmi2Boolean)):
            vs = self.read_variables[t]
            self.refs[t] = (fmi2ValueReference * len(vs))(*[v.vr for v in vs])
            self.values[t] = (ctype * len(vs))()
        self.real_index = {v.name: i for i, v in enumerate(self.read_variables["Real"])}

    def reads(self) -> list[Read]:
        return [Read(self._get[t], self.refs[t], len(self.values[t]), self.values[t], f"fmi2Get{t}")
                for t in VALUE_TYPES if len(self.values[t])]

    def connect_inputs(self, names: list[str]) -> None:
        """The Real inputs the master writes every step, in this order, into ``input_values``."""
        self.input_refs = (fmi2ValueReference * len(names))(*[self.variables[n].vr for n in names])
        self.input_values = (fmi2Real * len(names))()
        self.n_inputs = len(names)

    # --- set-up -----------------------------------------------------------------------------
    def call(self, method: str, *args, time: float = 0.0, **kwargs) -> None:
        """A public fmpy method outside the loop; a failed status becomes ``FmiCallFailed``."""
        try:
            getattr(self.fmu, method)(*args, **kwargs)
        except FMICallException as err:
            raise FmiCallFailed(self.name, err.function, err.status, time) from None

    def setup(self, start: float, stop: float) -> None:
        self.call("setupExperiment", startTime=start, stopTime=stop, time=start)

    def set(self, name: str, value, time: float = 0.0) -> None:
        """Set one variable by name, converted to its FMI type."""
        v = self.variables[name]
        if v.type == "Real":
            self.call("setReal", [v.vr], [float(value)], time=time)
        elif v.type in ("Integer", "Enumeration"):
            self.call("setInteger", [v.vr], [int(value)], time=time)
        elif v.type == "Boolean":
            self.call("setBoolean", [v.vr], [bool(value)], time=time)
        else:
            self.call("setString", [v.vr], [str(value)], time=time)

    def set_start_values(self, values: dict) -> None:
        for name, value in values.items():
            self.set(name, value)

    def get(self, name: str):
        """The current value of one variable by name, as a Python value."""
        v = self.variables[name]
        kind = "Integer" if v.type == "Enumeration" else v.type
        try:
            value = getattr(self.fmu, f"get{kind}")([v.vr])[0]
        except FMICallException as err:
            raise FmiCallFailed(self.name, err.function, err.status, 0.0) from None
        if v.type == "Boolean":
            return bool(value)
        return value.decode() if isinstance(value, bytes) else value

    def parameter_values(self, typed: bool = False) -> dict:
        """Every parameter as the FMU reports it after initialization (one fmi2Get* call per type,
        in the model description's order), as text; ``typed``: what that text reads as (``as_value``),
        without making the text."""
        chosen = [v for v in self.variables.values() if v.causality in ("parameter", "calculatedParameter")]
        values = {}
        for kind, types in (("Real", ("Real",)), ("Integer", ("Integer", "Enumeration")), ("Boolean", ("Boolean",)),
                            ("String", ("String",))):
            of_kind = [v for v in chosen if v.type in types]
            if not of_kind:
                continue
            try:
                got = getattr(self.fmu, f"get{kind}")([v.vr for v in of_kind])
            except FMICallException as err:
                raise FmiCallFailed(self.name, err.function, err.status, 0.0) from None
            if kind == "String":
                texts = [value.decode() if isinstance(value, bytes) else value for value in got]
                values.update(zip((v.name for v in of_kind), map(as_value, texts) if typed else texts))
            elif kind == "Boolean":
                values.update((v.name, bool(value) if typed else repr(bool(value))) for v, value in zip(of_kind, got))
            else:  # a number's repr reads back as the same float
                values.update(zip((v.name for v in of_kind), map(float if typed else repr, got)))
        return {v.name: values[v.name] for v in chosen}

    # --- tear-down --------------------------------------------------------------------------
    def close(self, terminate: bool) -> None:
        if not self.instantiated:
            return
        self.instantiated = False
        try:
            if terminate:
                self.call("terminate")
        finally:
            self.fmu.freeInstance()


class ValueBlocks:
    """Every component's values read each step, in two contiguous blocks: Reals (float64), and
    Integers and Booleans (int32). Each Slave's value arrays become views into them (their values
    kept), so an observer copies a whole step in one operation (the Recorder: a numpy row)."""

    def __init__(self, slaves: list[Slave]):
        kinds = {"Real": 0, "Integer": 1, "Boolean": 1}
        sizes = [0, 0]
        for slave in slaves:
            for t, kind in kinds.items():
                sizes[kind] += len(slave.values[t])
        self.n_reals, self.n_integers = sizes
        self.reals = (fmi2Real * max(self.n_reals, 1))()  # never empty: ctypes and numpy views want one
        self.integers = (fmi2Integer * max(self.n_integers, 1))()
        self.offsets: dict[tuple[str, str], int] = {}  # (component, type) -> first element in its block
        used = [0, 0]
        for slave in slaves:
            for t, kind in kinds.items():
                block, old = (self.reals, self.integers)[kind], slave.values[t]
                view = (block._type_ * len(old)).from_buffer(block, used[kind] * ctypes.sizeof(block._type_))
                view[:] = old[:]
                slave.values[t] = view
                self.offsets[(slave.name, t)] = used[kind]
                used[kind] += len(old)

    def numpy(self):
        """The two blocks as numpy arrays of their exact sizes (views, not copies)."""
        return (np.ctypeslib.as_array(self.reals)[:self.n_reals],
                np.ctypeslib.as_array(self.integers)[:self.n_integers])


def as_value(text: str):
    """A parameter's text as a number where it is one, True or False, or else the text."""
    try:
        return float(text)
    except ValueError:
        return {"True": True, "False": False}.get(text, text)


def _status_of(public):
    """fmpy's public FMI function as one that returns the status code instead of raising."""
    def call(*args):
        try:
            return public(*args)
        except FMICallException as err:
            return err.status
    return call


# --- unpacked FMUs ----------------------------------------------------------------------------------
_unpacked: dict[tuple, str] = {}
_workdir: list[str] = []
_owner: list = []  # the locked .owner file of this process's folder (orchestrator/workdirs.py)


def unpacked(fmu: Path) -> str:
    """The folder where ``fmu`` is unpacked, once per file version and process.

    Runs in one process reuse it: a new folder per run would load another copy of each FMU's
    shared libraries every time (pythonfmu's is never unloaded). Removed at exit (``cleanup``).
    """
    st = fmu.stat()
    key = (str(fmu), st.st_mtime_ns, st.st_size)
    folder = _unpacked.get(key)
    if folder is None:
        if not _workdir:
            remove_folders_of_ended_processes()
            _workdir.append(tempfile.mkdtemp(prefix=WORKDIR_PREFIX))
            _owner.append(hold(_workdir[0]))
            _clean_at_the_end_of_a_pool_worker()
        folder = str(unpack(fmu, Path(_workdir[0]) / f"{len(_unpacked)}_{fmu.stem}"))
        _unpacked[key] = folder
    return folder


def _clean_at_the_end_of_a_pool_worker() -> None:
    """A multiprocessing worker leaves through os._exit, past atexit: it runs multiprocessing's
    own finalizers, so the cleanup is registered there too (where multiprocessing is in use)."""
    util = sys.modules.get("multiprocessing.util")
    if util is not None:
        util.Finalize(None, cleanup, exitpriority=0)


@atexit.register
def cleanup() -> None:
    """Remove every unpacked FMU of this process (also called before an ``os._exit``)."""
    for folder in _workdir:
        shutil.rmtree(folder, ignore_errors=True)
    _workdir.clear()
    for f in _owner:
        f.close()
    _owner.clear()
    remove_folders_of_ended_processes()  # and those of children that ended past their own handlers
    _unpacked.clear()
