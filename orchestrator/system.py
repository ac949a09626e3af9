"""The system-structure description: read a ``ssp/*.json`` file into plain dataclasses.

Syntax and schema errors are reported here, each naming the file and the JSON path; the checks
that need the FMUs' model descriptions are in ``validate.py``.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import jsonschema

from .errors import Problems

SCHEMA_PATH = Path(__file__).with_name("system.schema.json")
ALGORITHMS = ("gauss-seidel", "jacobi")


@dataclass
class Component:
    name: str
    fmu: Path                       # resolved against the system file's folder
    fmu_text: str                   # as written, for messages
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Endpoint:
    component: str
    variable: str

    @classmethod
    def parse(cls, text: str) -> "Endpoint":
        component, variable = text.split(".", 1)
        return cls(component, variable)

    def __str__(self) -> str:
        return f"{self.component}.{self.variable}"


@dataclass(frozen=True)
class Connection:
    start: Endpoint
    end: Endpoint
    index: int                      # position in the file, for messages


@dataclass(frozen=True)
class Event:
    target: Endpoint
    at: float
    value: float
    index: int


@dataclass
class System:
    path: Path
    name: str
    components: list[Component]
    connections: list[Connection]
    start: float
    stop: float
    step: float
    algorithm: str = "gauss-seidel"
    order: list[str] | None = None
    events: list[Event] = field(default_factory=list)
    mcap: Path | None = None
    signals: list[str] | None = None
    flush_interval: float = 1.0
    source_text: str = ""

    def component(self, name: str) -> Component:
        return next(c for c in self.components if c.name == name)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.source_text.encode()).hexdigest()

    @property
    def steps(self) -> int:
        return int(round((self.stop - self.start) / self.step))

    def output_path(self) -> Path:
        return self.mcap or Path("runs") / f"{self.name}.mcap"


@lru_cache(maxsize=1)
def schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text())


def json_path(parts) -> str:
    out = "$"
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else f".{p}"
    return out


def load(path: str | Path) -> System:
    """Read and schema-check a system file; raise ``Problems`` listing every error found."""
    path = Path(path)
    problems = Problems(path)
    if not path.is_file():
        problems.error("$", "cannot read the file: no such file")
        problems.raise_if_any()
    if path.suffix.lower() in (".ssp", ".ssd"):
        from .ssp import load_ssp  # SSP 1.0 archives and descriptions
        return load_ssp(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        problems.error("$", f"cannot read the file: {err}")
        problems.raise_if_any()
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        problems.error(f"line {err.lineno} column {err.colno}", f"invalid JSON: {err.msg}")
        problems.raise_if_any()
    validator = jsonschema.Draft202012Validator(schema())
    for err in sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path)):
        problems.error(json_path(err.absolute_path), _schema_message(err))
    problems.raise_if_any()
    return from_document(doc, path, text)


def _schema_message(err: jsonschema.ValidationError) -> str:
    if err.validator == "additionalProperties":
        allowed = sorted(err.schema.get("properties", {}))
        return f"{err.message}; valid keys: {', '.join(allowed)}"
    if err.validator == "pattern":
        if "\\." in err.validator_value:
            return f"{err.instance!r} is not of the form 'component.variable'"
        return f"{err.instance!r} is not a valid name (letters, digits and '_', not starting with a digit)"
    if err.validator == "enum":
        return f"{err.instance!r} is not one of {err.validator_value}"
    return err.message


def from_document(doc: dict, path: Path, text: str = "") -> System:
    base = path.parent
    components = [Component(c["name"], (base / c["fmu"]).resolve(), c["fmu"], dict(c.get("parameters", {})))
                  for c in doc["components"]]
    connections = [Connection(Endpoint.parse(c["from"]), Endpoint.parse(c["to"]), i)
                   for i, c in enumerate(doc["connections"])]
    events = [Event(Endpoint.parse(e["set"]), float(e["at"]), _number(e["value"]), i)
              for i, e in enumerate(doc.get("events", []))]
    exp = doc["experiment"]
    algo = doc.get("algorithm", {})
    out = doc.get("output", {})
    return System(
        path=path, name=doc.get("name", path.stem), components=components, connections=connections,
        start=float(exp.get("start", 0.0)), stop=float(exp["stop"]), step=float(exp["step"]),
        algorithm=algo.get("type", "gauss-seidel"), order=algo.get("order"), events=events,
        mcap=Path(out["mcap"]) if "mcap" in out else None, signals=out.get("signals"),
        flush_interval=float(out.get("flush_interval", 1.0)), source_text=text,
    )


def _number(value) -> float:
    return float(value) if not isinstance(value, str) else {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}[value]


def parse_assignment(text: str) -> tuple[Endpoint, Any]:
    """``comp.var=value`` from the command line; the value is read as JSON if it parses."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ValueError(f"--set {text!r}: expected component.variable=value, e.g. controller.lambda=2")
    target, raw = text.split("=", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return Endpoint.parse(target.strip()), value
