"""Drive one built FMU through fmpy, by variable name, for component-level tests."""
from __future__ import annotations

from pathlib import Path

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "fmus"
_extracted: dict[Path, str] = {}


def fmu_path(name: str) -> Path:
    return FMU_DIR / f"{name}.fmu"


class FmuUnderTest:
    """One instance of an FMU: ``set`` before ``initialize``, then ``step`` and ``get``.

    Log messages the FMU sends are kept in ``messages`` as (status, text).
    """

    def __init__(self, path: Path | str, instance_name: str = "uut", **parameters):
        path = Path(path)
        self.md = read_model_description(str(path))
        if path not in _extracted:
            _extracted[path] = extract(str(path))
        self.unzipdir = _extracted[path]
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def logger(env, name, status, category, message):
            self.messages.append((status, message.decode(errors="replace")))

        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self._callbacks = logging_callbacks(logger)  # kept alive as long as the instance
        self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks)
        self.fmu.setupExperiment(startTime=0.0)
        self.t = 0.0
        self.set(**parameters)

    def set(self, **values) -> None:
        for name, value in values.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                self.fmu.setString([v.valueReference], [str(value)])

    def get(self, name: str):
        v = self.vars[name]
        getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                  "Boolean": self.fmu.getBoolean, "String": self.fmu.getString}[v.type]
        value = getter([v.valueReference])[0]
        if v.type == "Boolean":
            return bool(value)
        return value.decode() if isinstance(value, bytes) else value

    def initialize(self) -> "FmuUnderTest":
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def step(self, h: float, **inputs) -> None:
        self.set(**inputs)
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def run(self, duration: float, h: float, outputs: tuple[str, ...], **inputs) -> list[dict]:
        """Step for ``duration`` with inputs held; return the outputs after every step."""
        rows = []
        for _ in range(int(round(duration / h))):
            self.step(h, **inputs)
            rows.append({"t": self.t, **{n: self.get(n) for n in outputs}})
        return rows

    def close(self) -> None:
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()


def logging_callbacks(logger) -> fmi2CallbackFunctions:
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks
