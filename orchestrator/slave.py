"""One FMU instance as the master sees it: names resolved to value references once, values moved
through preallocated ctypes arrays, every FMI status checked.

fmpy's ``getReal``/``setReal`` build new ctypes arrays on each call; the hot path here calls the
loaded FMI functions directly on arrays made once.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fmpy import calloc, extract, free
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2Integer, fmi2Real, fmi2ValueReference)

from .errors import RunFailed

STATUS_NAMES = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}
LOGGED_CAUSALITIES = ("input", "output", "local")  # parameters go into the metadata once


class FmiCallFailed(RunFailed):
    def __init__(self, component: str, function: str, status: int, time: float):
        self.component, self.function, self.status, self.time = component, function, status, time
        super().__init__(f"{component}: {function} returned {STATUS_NAMES.get(status, status)} "
                         f"at t = {time:g} s")


@dataclass
class Variable:
    name: str
    type: str
    vr: int
    causality: str
    unit: str | None
    description: str


class Slave:
    """An instantiated FMU; ``real_values``, ``int_values``, ``bool_values`` hold the last values
    read of every logged variable."""

    def __init__(self, name: str, fmu: Path, md, unzipdir: str, log):
        self.name = name
        self.fmu_path = fmu
        self.md = md
        self._log = log  # log(component, fmi_status, text): the execution adds the time
        self.variables = {v.name: Variable(v.name, v.type, v.valueReference, v.causality, v.unit,
                                           v.description or "") for v in md.modelVariables}
        # The master reads (and logs) every Real, Integer and Boolean input, output and local.
        self.logged = {t: [v for v in self.variables.values() if v.type == t and v.causality in LOGGED_CAUSALITIES]
                       for t in ("Real", "Integer", "Boolean")}
        self.real_vr, self.real_values = _arrays(fmi2ValueReference, fmi2Real, self.logged["Real"])
        self.int_vr, self.int_values = _arrays(fmi2ValueReference, fmi2Integer, self.logged["Integer"])
        self.bool_vr, self.bool_values = _arrays(fmi2ValueReference, fmi2Boolean, self.logged["Boolean"])
        self.real_index = {v.name: i for i, v in enumerate(self.logged["Real"])}
        self.input_vr = self.input_values = None
        self.n_inputs = 0

        def logger(env, instance, status, category, message):
            self._log(self.name, status, (message or b"").decode(errors="replace"))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        try:
            self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks)
        except Exception:
            raise RunFailed(f"{name}: fmi2Instantiate failed for {fmu}") from None
        self.instantiated = True
        f = self.fmu._functions
        self._component = self.fmu.component
        self._get_real, self._set_real = f["fmi2GetReal"], f["fmi2SetReal"]
        self._get_int, self._get_bool = f["fmi2GetInteger"], f["fmi2GetBoolean"]
        self._do_step = f["fmi2DoStep"]

    # --- set-up -----------------------------------------------------------------------------
    def read_only(self, names: list[str]) -> None:
        """Read just these Real variables each step (when nothing is logged)."""
        chosen = [self.variables[n] for n in dict.fromkeys(names)]
        self.logged = {"Real": chosen, "Integer": [], "Boolean": []}
        self.real_vr, self.real_values = _arrays(fmi2ValueReference, fmi2Real, chosen)
        self.int_vr, self.int_values = _arrays(fmi2ValueReference, fmi2Integer, [])
        self.bool_vr, self.bool_values = _arrays(fmi2ValueReference, fmi2Boolean, [])
        self.real_index = {v.name: i for i, v in enumerate(chosen)}

    def connect_inputs(self, names: list[str]) -> None:
        """The inputs the master writes every step, in this order, into ``input_values``."""
        self.input_vr = (fmi2ValueReference * len(names))(*[self.variables[n].vr for n in names])
        self.input_values = (fmi2Real * len(names))()
        self.n_inputs = len(names)

    def set_start_values(self, values: dict) -> None:
        for name, value in values.items():
            v = self.variables[name]
            vr = [v.vr]
            if v.type == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def parameter_values(self) -> dict[str, str]:
        """Every parameter as the FMU reports it after initialization, as text."""
        out = {}
        for v in self.variables.values():
            if v.causality not in ("parameter", "calculatedParameter"):
                continue
            getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                      "Enumeration": self.fmu.getInteger, "Boolean": self.fmu.getBoolean,
                      "String": self.fmu.getString}[v.type]
            value = getter([v.vr])[0]
            out[v.name] = value.decode() if isinstance(value, bytes) else repr(value)
        return out

    def call(self, function: str, *args, time: float = 0.0) -> None:
        """An FMI call outside the hot path, with its status checked."""
        status = self.fmu._functions[function](self._component, *args)
        if status > 1:
            raise FmiCallFailed(self.name, function, status, time)

    def setup(self, start: float, stop: float) -> None:
        self.call("fmi2SetupExperiment", 0, 0.0, start, 1, stop, time=start)

    # --- hot path ---------------------------------------------------------------------------
    def reads(self) -> list[tuple]:
        """(fmi2Get function, value references, count, values, name) for each non-empty type."""
        return [(fn, vr, len(values), values, fname) for fn, vr, values, fname in (
            (self._get_real, self.real_vr, self.real_values, "fmi2GetReal"),
            (self._get_int, self.int_vr, self.int_values, "fmi2GetInteger"),
            (self._get_bool, self.bool_vr, self.bool_values, "fmi2GetBoolean")) if len(values)]

    def hot_path(self) -> tuple:
        """Everything the stepping loop touches, resolved once: the component pointer, the FMI
        functions, the input and output arrays."""
        return (self._component, self._set_real, self._do_step, self.input_vr, self.input_values,
                self.n_inputs, self.reads())

    # --- tear-down --------------------------------------------------------------------------
    def close(self, terminate: bool) -> None:
        if not self.instantiated:
            return
        self.instantiated = False
        try:
            if terminate:
                self.fmu._functions["fmi2Terminate"](self._component)
        finally:
            self.fmu.freeInstance()


def _arrays(vr_type, value_type, variables):
    n = len(variables)
    return (vr_type * n)(*[v.vr for v in variables]), (value_type * n)()


def extract_all(paths: list[Path], workdir: Path) -> dict[Path, str]:
    """Unzip each distinct FMU once into ``workdir``."""
    out = {}
    for i, p in enumerate(dict.fromkeys(paths)):
        target = workdir / f"{i}_{p.stem}"
        out[p] = extract(str(p), unzipdir=str(target))
    return out

