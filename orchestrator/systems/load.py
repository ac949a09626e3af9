"""Read a system file (``ssp/*.json``, SSP-like; or an SSP 1.0 ``.ssp``/``.ssd``) into a ``System``.

Syntax and schema errors are reported here, each naming the file and the JSON path; the checks
that need the FMUs' model descriptions are in ``validate.py``.
"""
from __future__ import annotations

import json
import os
import math
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..errors import Problems
from .model import Component, Connection, Endpoint, Event, System

SCHEMA_PATH = Path(__file__).with_name("system.schema.json")
ALGORITHMS = ("gauss-seidel", "jacobi")


@lru_cache(maxsize=1)
def schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text())


def json_path(parts) -> str:
    out = "$"
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else f".{p}"
    return out


MAX_FILE_BYTES = 16 * 1024 * 1024  # a system or campaign file is a few kB; more is not one


class DuplicateKey(ValueError):
    pass


def _refuse_duplicates(pairs):
    """json's object hook: a key given twice is an error, not a silent last-one-wins."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise DuplicateKey(key)
        out[key] = value
    return out


def read_json(path: Path, problems: Problems, what: str = "a system file"):
    """The JSON document of a regular file, or every reason it is not one recorded in ``problems``
    (raised at once): not a regular file (a FIFO, a device), too large, not UTF-8, invalid JSON,
    nested too deep, a key given twice in one object."""
    try:
        exists = path.is_file()
        size = path.stat().st_size if exists else 0
    except (OSError, ValueError) as err:  # a NUL byte, a name too long, a path under a file
        problems.error("$", f"cannot read the file: {_why(err)}")
        problems.raise_if_any()
    if not exists:
        problems.error("$", "cannot read the file: no such file" if not path.exists() else
                       "cannot read the file: not a regular file (a folder, a FIFO or a device)")
        problems.raise_if_any()
    if size > MAX_FILE_BYTES:
        problems.error("$", f"cannot read the file: {size} bytes; {what} is at most {MAX_FILE_BYTES} bytes")
        problems.raise_if_any()
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        problems.error("$", f"cannot read the file: {_why(err)}")
        problems.raise_if_any()
    try:
        return json.loads(text, object_pairs_hook=_refuse_duplicates), text
    except json.JSONDecodeError as err:
        problems.error(f"line {err.lineno} column {err.colno}", f"invalid JSON: {err.msg}")
    except DuplicateKey as err:
        problems.error("$", f"the key {str(err)!r} is given twice in one object; give each once")
    except RecursionError:
        problems.error("$", f"JSON nested too deep to read ({what} is a few levels deep)")
    problems.raise_if_any()


def _why(err: Exception) -> str:
    """An OSError's reason without the path (the message names the file already)."""
    return err.strerror if isinstance(err, OSError) and err.strerror else str(err)


def load(path: str | Path) -> System:
    """Read and schema-check a system file; raise ``InvalidSystem`` listing every error found."""
    path = Path(path)
    problems = Problems(path)
    if path.suffix.lower() == ".fmu":
        return from_fmu(path)
    if path.suffix.lower() in (".ssp", ".ssd"):
        try:
            exists = path.is_file()
        except (OSError, ValueError) as err:  # a NUL byte, a name too long
            problems.error("$", f"cannot read the file: {_why(err)}")
            problems.raise_if_any()
        if not exists:
            problems.error("$", "cannot read the file: no such file")
            problems.raise_if_any()
        from .ssp import load_ssp  # SSP 1.0 archives and descriptions
        return load_ssp(path)
    doc, text = read_json(path, problems)
    import jsonschema  # here: a campaign's worker is handed systems, never files, and skips its 90 ms
    validator = jsonschema.Draft202012Validator(schema())
    for err in sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path)):
        problems.error(json_path(err.absolute_path), _schema_message(err))
    for i, comp in enumerate(doc.get("components", []) if not problems.errors else []):
        why = _unusable_path(comp["fmu"])
        if why:
            problems.error(f"$.components[{i}].fmu", why)
    problems.raise_if_any()
    return from_document(doc, path, text)


def _unusable_path(text: str) -> str:
    """Why a path cannot name a file on this system (a NUL byte, a name or a path too long), or ''."""
    if "\0" in text:
        return "the path holds a NUL byte, which no file name can"
    encoded = os.fsencode(text)
    if len(encoded) > 4000 or any(len(part) > 255 for part in encoded.split(b"/")):
        return (f"the path is {len(encoded)} bytes long: valid is a path of at most 4000 bytes whose parts are at "
                f"most 255 bytes each (Linux's limits)")
    return ""


def _schema_message(err: "jsonschema.ValidationError") -> str:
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
        output_interval=out.get("output_interval", 1),
        flush_interval=float(out.get("flush_interval", 1.0)), source_text=text,
    )


def from_fmu(path: Path) -> System:
    """One FMU as a system of one component, as ``fmpy simulate`` runs it: the component is named
    by its modelIdentifier, its variables keep their own names, its inputs keep their start values
    (or those set), and the experiment is its DefaultExperiment. Without a stepSize the step is
    fmpy's (validate.single_fmu_step, once the stop time is known); without a stopTime it must be given."""
    from .validate import model_description
    problems = Problems(path)
    try:
        md = model_description(path)
    except Exception as err:
        problems.error("$", f"cannot use the FMU: {err}")
        problems.raise_if_any()
    if md.coSimulation is None:
        problems.error("$", f"{path.name} is not a co-simulation FMU (this master steps co-simulation FMUs)")
        problems.raise_if_any()
    exp = md.defaultExperiment
    start = float(exp.startTime) if exp is not None and exp.startTime is not None else 0.0
    stop = float(exp.stopTime) if exp is not None and exp.stopTime is not None else math.nan
    step = float(exp.stepSize) if exp is not None and exp.stepSize is not None else math.nan
    name = md.coSimulation.modelIdentifier
    return System(path=path, name=md.modelName or name, components=[Component(name, path.resolve(), str(path))],
                  connections=[], start=start, stop=stop, step=step, single_fmu=True)


def _number(value) -> float:
    return float(value) if not isinstance(value, str) else {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}[value]


def parse_assignment(text: str, single: bool = False) -> tuple[str, Any]:
    """``comp.var=value`` from the command line -> ("comp.var", value); the value is read as JSON
    if it parses, else kept as text. ``single``: one FMU alone, ``var=value``."""
    if single and "=" not in text:
        raise ValueError(f"--set {text!r}: expected variable=value, e.g. delta_cmd=0.1")
    if not single and ("=" not in text or "." not in text.split("=", 1)[0]):
        raise ValueError(f"--set {text!r}: expected component.variable=value, e.g. controller.lambda=2")
    target, raw = text.split("=", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return target.strip(), value
