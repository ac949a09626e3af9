"""Check a system against its FMUs' model descriptions before any FMU is instantiated.

Every problem names the file, the JSON path or component.variable, and what would be valid.
Errors stop the run; warnings (unconnected inputs, undeclared units) are reported and the run goes
on.
"""
from __future__ import annotations

import math
import sys
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

from fmpy import read_model_description

from ..builders import build_hint
from ..errors import Problems, nearest, shown
from .model import Endpoint, System

_PYTHON_TYPES = {"Real": (int, float), "Integer": (int,), "Boolean": (bool,), "String": (str,),
                 "Enumeration": (int,)}


RESERVED_NAMES = ("log",)


def read_descriptions(system: System, problems: Problems) -> dict:
    descriptions = {}
    seen = set()
    for i, comp in enumerate(system.components):
        where = f"$.components[{i}]"
        if comp.name in seen:
            problems.error(f"{where}.name", f"component name '{comp.name}' is used twice")
        if comp.name in RESERVED_NAMES:
            problems.error(f"{where}.name", f"'{comp.name}' is reserved (the log's /{comp.name} channel); "
                                            f"name the component otherwise")
        seen.add(comp.name)
        if not comp.fmu.is_file():
            problems.error(f"{where}.fmu", f"FMU not found: {comp.fmu}; {build_hint(comp.fmu)}")
            continue
        try:
            md = model_description(comp.fmu)
        except Exception as err:  # a broken or unsafe archive, XML, no binary: say which and why
            problems.error(f"{where}.fmu", f"component {comp.name!r}: cannot use {shown(comp.fmu)}: {err}")
            continue
        if md.coSimulation is None:
            problems.error(f"{where}.fmu", f"{comp.fmu.name} is an FMI 2.0 model-exchange FMU only; this master "
                                           f"runs FMI 2.0 co-simulation FMUs")
            continue
        descriptions[comp.name] = md
    return descriptions


def model_description(fmu: Path):
    """The FMU's model description, read once per file version (campaigns check thousands of
    systems that share a few FMUs)."""
    st = fmu.stat()
    return _model_description(str(fmu), st.st_mtime_ns, st.st_size)


@lru_cache(maxsize=64)
def _model_description(path: str, mtime_ns: int, size: int):
    """What the run would refuse, refused here first: the archive's limits and paths
    (archives.check), then a co-simulation binary for this platform under the modelIdentifier."""
    import zipfile
    from fmpy import platform, sharedLibraryExtension
    from .archives import ArchiveRefused, check as check_archive
    try:
        with zipfile.ZipFile(path) as z:
            names = {i.filename for i in check_archive(z, "the archive")}
    except zipfile.BadZipFile as err:
        raise ArchiveRefused(f"not a zip archive ({err})") from None
    md = read_model_description(path, validate=False)
    if md.fmiVersion != "2.0":
        offered = [kind for kind, attr in (("co-simulation", "coSimulation"), ("model exchange", "modelExchange"),
                                           ("scheduled execution", "scheduledExecution"))
                   if getattr(md, attr, None) is not None]
        raise ArchiveRefused(f"it is an FMI {md.fmiVersion} FMU ({', '.join(offered) or 'no interface'}); this "
                             f"master runs FMI 2.0 co-simulation FMUs")
    if md.coSimulation is not None:
        binary = f"binaries/{platform}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"
        if binary not in names:
            raise ArchiveRefused(f"it has no {binary}: no binary for this platform under its modelIdentifier "
                                 f"{md.coSimulation.modelIdentifier!r}")
    return md


def single_fmu_step(system: System) -> float:
    """fmpy's step for a co-simulation FMU without a DefaultExperiment stepSize: simulate_fmu then
    steps by its output interval, ``fmpy.util.auto_interval`` of the span (500 to 1000 steps of a
    round size), so that ``run X.fmu`` equals ``simulate_fmu(X)``. Here, not at loading: the
    stop time may still be overridden until the system is checked."""
    from fmpy.util import auto_interval
    return float(auto_interval(system.stop - system.start))


def variables(md) -> dict:
    return {v.name: v for v in md.modelVariables}


def check(system: System) -> tuple[System, Problems]:
    """Check ``system`` against its FMUs; return it with the model descriptions attached
    (``descriptions``, ``checked``) and the warnings. Errors raise ``InvalidSystem``."""
    problems = Problems(system.path)
    if system.single_fmu and math.isnan(system.step) and math.isfinite(system.stop) and system.stop > system.start:
        system = replace(system, step=single_fmu_step(system))
    _check_experiment(system, problems)
    mds = read_descriptions(system, problems)
    names = [c.name for c in system.components]
    var_tables = {name: variables(md) for name, md in mds.items()}

    def lookup(endpoint, where):
        if endpoint.component not in names:
            problems.error(where, f"unknown component '{endpoint.component}'{nearest(endpoint.component, names)}; "
                                  f"components: {', '.join(names)}")
            return None
        table = var_tables.get(endpoint.component)
        if table is None:
            return None  # its FMU is missing: already reported
        var = table.get(endpoint.variable)
        if var is None:
            problems.error(where, f"'{endpoint}': {endpoint.component} has no variable "
                                  f"'{endpoint.variable}'{nearest(endpoint.variable, table)}")
        return var

    fed = {}
    for conn in system.connections:
        where = f"$.connections[{conn.index}]"
        src = lookup(conn.start, where + ".from")
        dst = lookup(conn.end, where + ".to")
        if src is None or dst is None:
            continue
        if src.causality != "output":
            problems.error(where + ".from", f"'{conn.start}' has causality {src.causality}: "
                                            f"a connection starts at an output")
        if dst.causality != "input":
            problems.error(where + ".to", f"'{conn.end}' has causality {dst.causality}: "
                                          f"a connection ends at an input")
        if src.type != dst.type:
            problems.error(where, f"type mismatch: '{conn.start}' is {src.type}, '{conn.end}' is {dst.type}")
        elif src.type == "Real":
            if src.unit and dst.unit and src.unit != dst.unit:
                problems.error(where, f"unit mismatch: '{conn.start}' is in {src.unit}, '{conn.end}' in "
                                      f"{dst.unit}; units are not converted: connect variables of one unit")
            elif bool(src.unit) != bool(dst.unit):
                problems.warning(where, f"'{conn.start}' ({src.unit or 'no unit'}) -> '{conn.end}' "
                                        f"({dst.unit or 'no unit'}): one side declares no unit")
        if conn.end in fed:
            problems.error(where + ".to", f"input '{conn.end}' is fed twice (also by $.connections[{fed[conn.end]}])")
        fed.setdefault(conn.end, conn.index)

    for i, comp in enumerate(system.components):
        table = var_tables.get(comp.name)
        if table is None:
            continue
        for pname, value in comp.parameters.items():
            _check_value(problems, f"$.components[{i}].parameters.{pname}", comp.name, table, pname, value)
        unconnected = [v.name for v in table.values()
                       if v.causality == "input" and all(e.end != Endpoint(comp.name, v.name) for e in system.connections)]
        if unconnected and not system.single_fmu:  # alone, an FMU's inputs are meant to keep them
            problems.warning(comp.name, f"inputs not connected (they keep their start values): {', '.join(unconnected)}")

    for ev in system.events:
        where = f"$.events[{ev.index}].set"
        var = lookup(ev.target, where)
        if var is not None and (var.causality != "input" or var.type != "Real"):
            problems.error(where, f"'{ev.target}' is a {var.causality} {var.type}: events set Real inputs")

    if system.order is not None:
        missing = sorted(set(names) - set(system.order))
        unknown = [n for n in system.order if n not in names]
        if missing or unknown or len(system.order) != len(set(system.order)):
            problems.error("$.algorithm.order", f"the order must name every component once: "
                                                f"missing {missing}, unknown {unknown}; components: {', '.join(names)}")
    if system.algorithm == "gauss-seidel" and not problems.errors:
        cycle = algebraic_loop(system, mds)
        if cycle:
            problems.error("$.connections", "algebraic loop through direct feedthrough under Gauss-Seidel: "
                                            + " -> ".join(cycle) + "; break it with a component without "
                                            "feedthrough, or use --algorithm jacobi")
    if system.signals:
        for k, sig in enumerate(system.signals):
            comp, var = sig.split(".", 1)
            if comp not in names:
                problems.error(f"$.output.signals[{k}]", f"unknown component '{comp}'{nearest(comp, names)}")
            elif var != "*" and comp in var_tables and var not in var_tables[comp]:
                problems.error(f"$.output.signals[{k}]", f"{comp} has no variable '{var}'{nearest(var, var_tables[comp])}")
            elif var != "*" and comp in var_tables:
                v = var_tables[comp][var]
                if v.causality not in ("input", "output", "local") or v.type not in ("Real", "Integer", "Boolean"):
                    problems.error(f"$.output.signals[{k}]", f"'{sig}' is a {v.causality} {v.type}: the log records "
                                                             f"inputs, outputs and locals of type Real, Integer or "
                                                             f"Boolean at every step (parameters go into its metadata)")
    problems.raise_if_any()
    return replace(system, descriptions=mds, checked=True, warnings=tuple(problems.warnings)), problems


MAX_STEPS = 10_000_000       # a run of more steps must say so (System.max_steps, --max-steps)
LATEST_TIME = 9.0e9          # s: the log stamps times in int64 nanoseconds (2^63 ns = 9.2e9 s)


def _check_experiment(system: System, problems: Problems) -> None:
    for key in ("start", "stop", "step"):
        value = getattr(system, key)
        if system.single_fmu and isinstance(value, float) and math.isnan(value):
            option = {"stop": "--stop-time", "step": "--step"}.get(key, key)
            problems.error(f"$.experiment.{key}", f"the FMU's DefaultExperiment gives no {key} time: give "
                                                  f"{option} ({key if key == 'step' else 'stop_time'}= in the API)")
            return
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            problems.error(f"$.experiment.{key}", f"{value!r}: valid is a finite number")
            return
    if not 0.0 <= system.start < LATEST_TIME:
        problems.error("$.experiment.start", f"{system.start!r}: valid is 0 <= start < {LATEST_TIME:g} s "
                                             f"(the log stamps time in nanoseconds from 0)")
        return
    if system.stop >= LATEST_TIME:
        problems.error("$.experiment.stop", f"{system.stop!r}: valid is < {LATEST_TIME:g} s "
                                            f"(the log stamps time in nanoseconds)")
        return
    span = system.stop - system.start
    if span <= 0:
        problems.error("$.experiment", f"stop ({system.stop:g}) must be after start ({system.start:g})")
        return
    if system.step <= 0:
        problems.error("$.experiment.step", f"step {system.step!r} must be a finite number > 0")
        return
    n = span / system.step
    if not math.isfinite(n) or n > 1e15:
        problems.error("$.experiment.step", f"step {system.step:g} s makes {n:g} steps of "
                                            f"{system.start:g}..{system.stop:g} s: far beyond the step budget of "
                                            f"{system.max_steps:,}; valid are steps like {span / 1000:g} s")
        return
    if round(n) < 1:
        problems.error("$.experiment.step", f"step {system.step:g} s is longer than the run "
                                            f"({system.start:g}..{system.stop:g} s): zero steps")
        return
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        lower = span / math.ceil(n)
        problems.error("$.experiment.step", f"step {system.step:g} s does not divide the interval "
                                            f"{system.start:g}..{system.stop:g} s ({n:.4f} steps); "
                                            f"valid are steps like {lower:g} s ({math.ceil(n)} steps)")
        return
    if round(n) > system.max_steps:
        problems.error("$.experiment", f"{round(n):,} steps: more than the step budget of {system.max_steps:,}; "
                                       f"raise it with --max-steps (or max_steps in the API) if you mean it")
    if isinstance(system.output_interval, bool) or not isinstance(system.output_interval, int) \
            or system.output_interval < 1:
        problems.error("$.output.output_interval", f"{system.output_interval!r}: valid is a whole number >= 1 "
                                                   "(log every k-th step)")
    if not (math.isfinite(system.flush_interval) and system.flush_interval > 0):
        problems.error("$.output.flush_interval", f"{system.flush_interval!r}: valid is a finite number > 0 (s)")
    for ev in system.events:
        if not (math.isfinite(ev.at) and system.start <= ev.at < system.stop):
            problems.error(f"$.events[{ev.index}].at", f"{ev.at!r}: valid is a time in "
                                                       f"[{system.start:g}, {system.stop:g}) s, when the run can act on it")


def _check_value(problems, where, comp, table, name, value) -> None:
    var = table.get(name)
    if var is None:
        problems.error(where, f"{comp} has no variable '{name}'{nearest(name, table)}")
        return
    if var.causality not in ("parameter", "input"):
        problems.error(where, f"'{comp}.{name}' has causality {var.causality}: only parameters and inputs "
                              f"take values")
        return
    if var.variability == "constant":
        problems.error(where, f"'{comp}.{name}' is a constant")
        return
    if isinstance(value, str) and "\x00" in value:
        problems.error(where, f"'{comp}.{name}' holds a NUL character, which FMI strings cannot carry")
        return
    if isinstance(value, int) and not isinstance(value, bool) and var.type in ("Integer", "Enumeration") \
            and not -2**31 <= value < 2**31:
        problems.error(where, f"'{comp}.{name}' = {value}: valid is a 32-bit integer (FMI 2.0 fmi2Integer)")
        return
    if isinstance(value, int) and not isinstance(value, bool) and var.type == "Real" and abs(value) > 1e308:
        problems.error(where, f"'{comp}.{name}' = {str(value)[:20]}...: valid is a finite number")
        return
    ok = _PYTHON_TYPES[var.type]
    if isinstance(value, bool) and var.type != "Boolean" or not isinstance(value, ok):
        problems.error(where, f"'{comp}.{name}' is {var.type}; {value!r} is a {type(value).__name__}")
        return
    if var.type == "Real":
        if not math.isfinite(value):
            problems.error(where, f"'{comp}.{name}' = {value!r}: valid is a finite number")
        elif var.min is not None and value < float(var.min) or var.max is not None and value > float(var.max):
            problems.error(where, f"'{comp}.{name}' = {value!r} is outside the range its FMU declares: "
                                  f"valid is {declared_range(var)}")


def declared_range(var) -> str:
    """A variable's min/max as a reader says it; min = the smallest positive double means > 0
    (FMI 2.0 bounds are inclusive, so that is how an FMU declares a strict bound)."""
    parts = []
    if var.min is not None:
        low = float(var.min)
        parts.append("> 0" if low == sys.float_info.min else f">= {low:g}")
    if var.max is not None:
        high = float(var.max)
        parts.append("< 0" if high == -sys.float_info.min else f"<= {high:g}")
    return " and ".join(parts)


def algebraic_loop(system: System, mds: dict) -> list[str] | None:
    """A cycle of connections and direct feedthrough (ModelStructure dependencies), or None."""
    graph: dict[str, list[str]] = {}
    for conn in system.connections:
        graph.setdefault(str(conn.start), []).append(str(conn.end))
    for comp, md in mds.items():
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        for unknown in md.outputs:
            deps = unknown.dependencies
            # No dependencies attribute: the output may depend on every input (FMI 2.0).
            sources = inputs if deps is None else [d for d in deps if d.causality == "input"]
            for i in sources:
                graph.setdefault(f"{comp}.{i.name}", []).append(f"{comp}.{unknown.variable.name}")
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in graph.get(node, ()):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None
