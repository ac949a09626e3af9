"""The system-structure description as plain data: components, connections, experiment, events.

A ``System`` is never changed in place: ``with_parameters`` and ``with_experiment`` return a new
one, recording what changed in ``overrides`` (which the run log keeps). ``check`` (validate.py)
attaches the FMUs' model descriptions, so that a checked system runs without reading them again.
"""
from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping


def safe_file_name(name: str) -> str:
    """A system name reduced to a file name: letters, digits, '-', '_', '.', no leading dot,
    at most 100 characters ("../../x" -> "x", "/etc/passwd" -> "etc_passwd")."""
    import re
    cleaned = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._-")
    cleaned = re.sub(r"\.{2,}", ".", cleaned)[:100]
    return cleaned or "run"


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
    output_interval: int = 1        # log every k-th step (and the last)
    flush_interval: float = 1.0
    source_text: str = ""
    max_steps: int = 10_000_000     # the step budget (validate.MAX_STEPS); more must be asked for
    single_fmu: bool = False        # one FMU run alone (load.from_fmu): its variables are set by their own names
    # What the caller changed from the file ({"set": {...}, "stop": ..., ...}), for the log.
    overrides: dict = field(default_factory=dict)
    # The FMUs' model descriptions by component, attached by ``check``; None until then.
    descriptions: dict | None = field(default=None, repr=False, compare=False)
    checked: bool = field(default=False, repr=False, compare=False)
    warnings: tuple[str, ...] = field(default=(), repr=False, compare=False)  # found by ``check``

    def component(self, name: str) -> Component:
        return next(c for c in self.components if c.name == name)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.source_text.encode()).hexdigest()

    @property
    def steps(self) -> int:
        return int(round((self.stop - self.start) / self.step))

    def output_path(self) -> Path:
        """The log's path: the file's or the caller's, else runs/<the name as a safe file name>."""
        return self.mcap or Path("runs") / f"{safe_file_name(self.name)}.mcap"

    # --- new systems from this one ----------------------------------------------------------
    def with_parameters(self, values: Mapping[str, Any]) -> "System":
        """A new system with ``{"component.variable": value}`` set as start values.

        An unknown component raises ``InvalidSystem`` at once; an unknown variable or a value the
        FMU would refuse is found by ``check`` (which ``simulate`` runs), with the same messages
        as ``validate``.
        """
        from ..errors import Problems, nearest

        if not values:
            return self
        components = [replace(c, parameters=dict(c.parameters)) for c in self.components]
        by_name = {c.name: c for c in components}
        problems = Problems(self.path)
        changed = dict(self.overrides.get("set", {}))
        for key, value in values.items():
            target = str(key)
            if "." not in target:
                problems.error(f"parameter {target!r}", "expected 'component.variable', e.g. 'controller.lambda'")
                continue
            ep = Endpoint.parse(target)
            if ep.component not in by_name:
                problems.error(f"parameter {target!r}", f"unknown component '{ep.component}'"
                                                        f"{nearest(ep.component, by_name)}; components: "
                                                        f"{', '.join(by_name)}")
                continue
            by_name[ep.component].parameters[ep.variable] = value
            changed[target] = value
        problems.raise_if_any()
        return self._derived(components=components, overrides={**self.overrides, "set": changed})

    def with_components(self, fills: Mapping[str, tuple[Path, dict]]) -> "System":
        """A new system in which other FMUs fill some components: ``{component: (fmu, parameters)}``.
        The connections stay. A component that changes FMU takes ``parameters`` alone (the file's were
        the other FMU's); one that keeps its FMU takes them over the file's. An unknown component
        raises ``InvalidSystem``; the rest is ``check``'s."""
        from ..errors import Problems, nearest

        if not fills:
            return self
        names = [c.name for c in self.components]
        problems = Problems(self.path)
        for name in fills:
            if name not in names:
                problems.error(f"component {name!r}", f"unknown{nearest(name, names)}; components: {', '.join(names)}")
        problems.raise_if_any()
        def filled(c: Component) -> Component:
            fmu, parameters = Path(fills[c.name][0]), dict(fills[c.name][1])
            same = fmu.resolve() == Path(c.fmu).resolve()
            return replace(c, fmu=fmu, fmu_text=c.fmu_text if same else str(fmu),
                           parameters={**c.parameters, **parameters} if same else parameters)

        components = [filled(c) if c.name in fills else c for c in self.components]
        changed = {**self.overrides.get("fmu", {}), **{n: str(f) for n, (f, _) in fills.items()}}
        # (the descriptions were the old FMUs': check reads the new ones)
        return self._derived(components=components, overrides={**self.overrides, "fmu": changed}, descriptions=None)

    def with_experiment(self, *, stop: float | None = None, step: float | None = None,
                        algorithm: str | None = None, start: float | None = None,
                        output: Path | str | None = None, max_steps: int | None = None,
                        signals: list[str] | None = None, output_interval: int | None = None) -> "System":
        """A new system with another experiment, master algorithm, log path, logged signals, log
        interval (every k-th step) or step budget."""
        changes, noted = {}, {}
        for key, value in (("start", start), ("stop", stop), ("step", step), ("algorithm", algorithm),
                           ("max_steps", max_steps), ("signals", signals), ("output_interval", output_interval)):
            if value is not None:
                changes[key] = value
                noted[key] = value
        if output is not None:
            changes["mcap"] = Path(output)
            noted["output"] = str(output)
        if not changes:
            return self
        return self._derived(overrides={**self.overrides, **noted}, **changes)

    def _derived(self, **changes) -> "System":
        """A copy with ``changes``; it keeps the model descriptions but must be checked again."""
        new = replace(self, checked=False, warnings=(), **changes)
        new.events = list(self.events)
        new.order = copy.copy(self.order)
        return new
