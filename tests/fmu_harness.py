"""Drive one built FMU by variable name, for component-level tests, through the orchestrator's own
FMU driver (orchestrator.master.slave.Slave): one driver for the master and the tests."""
from __future__ import annotations

from pathlib import Path

from fmpy import extract, read_model_description

from orchestrator.master.slave import Slave

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "fmus"
_extracted: dict[Path, str] = {}


def fmu_path(name: str) -> Path:
    return FMU_DIR / f"{name}.fmu"


class FmuUnderTest:
    """One instance of an FMU: ``set`` before ``initialize``, then ``step`` and ``get``.

    Log messages the FMU sends are kept in ``messages`` as (status, text); ``fmu`` is the fmpy
    FMU2Slave, for tests that make FMI calls of their own.
    """

    def __init__(self, path: Path | str, instance_name: str = "uut", **parameters):
        path = Path(path)
        self.md = read_model_description(str(path))
        if path not in _extracted:  # one folder per FMU for the whole session, as the master does
            _extracted[path] = extract(str(path))
        self.unzipdir = _extracted[path]
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.slave = Slave(instance_name, path, self.md, self.unzipdir,
                           lambda component, status, text: self.messages.append((status, text)))
        self.fmu = self.slave.fmu
        self.fmu.setupExperiment(startTime=0.0)
        self.t = 0.0
        self.set(**parameters)

    def set(self, **values) -> None:
        for name, value in values.items():
            self.slave.set(name, value, time=self.t)

    def get(self, name: str):
        return self.slave.get(name)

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
            self.slave.close(terminate=True)
        except Exception:  # an instance that refused cannot terminate; it is freed all the same
            pass


def run_checked(cmd, cwd, env, timeout=900):
    """A command that must succeed; its output in the failure message if it does not."""
    import subprocess
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} -> {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r
