"""The campaign file: read, schema-checked, resolved into cases, every case checked against the
system's FMUs before any worker starts. Every problem names the file and the field."""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import jsonschema

from ..errors import InvalidSystem, Problems
from ..systems.load import json_path, read_json
from . import design as designs
from . import expressions
from . import metrics as metric_kinds

SCHEMA_PATH = Path(__file__).with_name("campaign.schema.json")
KEEP_LOGS = ("none", "failed", "all")
DEFAULT_TIMEOUT_S, DEFAULT_RETRIES = 600.0, 2


@lru_cache(maxsize=1)
def schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text())


@dataclass(frozen=True)
class Case:
    index: int
    key: str                 # content hash: system file, FMUs, parameters, experiment, metrics
    factors: dict
    parameters: dict         # component.variable -> value
    variant: str = ""        # which FMUs fill the components (Campaign.systems); "": the system file's


@dataclass
class Campaign:
    path: Path
    name: str
    document: dict
    system: object           # the checked orchestrator System, with the experiment applied
    factors: list
    design: dict
    set: dict
    metrics: list
    keep_logs: str = "failed"
    timeout_s: float = DEFAULT_TIMEOUT_S
    retries: int = DEFAULT_RETRIES
    cases: list[Case] = field(default_factory=list)
    fmu_sha256: dict = field(default_factory=dict)
    # variant -> the checked system its cases run: the file's ("") or, for a factor with
    # "components", the one in which the level's FMUs fill those components
    systems: dict = field(default_factory=dict)
    variant_fmu_sha256: dict = field(default_factory=dict)

    def resolved(self) -> dict:
        """What campaign.json records: the file as written, its cases' count, the FMUs' hashes."""
        return {"file": str(self.path), "campaign": self.document, "cases": len(self.cases),
                "system": str(self.system.path), "system_sha256": self.system.sha256,
                "experiment": {"start": self.system.start, "stop": self.system.stop, "step": self.system.step,
                               "algorithm": self.system.algorithm},
                "fmu_sha256": self.fmu_sha256,
                **({"variants": self.variant_fmu_sha256} if self.variant_fmu_sha256 else {})}

    def system_of(self, case: Case):
        """The checked system ``case`` runs (with its FMUs, before its parameters)."""
        return self.systems.get(case.variant, self.system)


# The columns every row has; a factor or a metric may not take one of these names.
RESERVED_COLUMNS = ("case", "index", "run", "status", "reason", "steps", "loop_s", "log", "wall_s", "worker",
                    "finished")
# Counts that JSON may spell 4.0: taken as whole numbers.
_WHOLE = {("design", "samples"), ("design", "seed"), ("design", "levels"), ("retries",)}


def _non_finite(doc, where="$"):
    """JSON paths of NaN and Infinity anywhere in the document (Python's json reads both)."""
    stack, out = [(doc, where)], []
    while stack:
        node, at = stack.pop()
        if isinstance(node, float) and not math.isfinite(node):
            out.append(at)
        elif isinstance(node, dict):
            stack.extend((v, f"{at}.{k}") for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, f"{at}[{i}]") for i, v in enumerate(node))
    return sorted(out)


def _whole_numbers(doc: dict, problems: Problems) -> None:
    """4.0 for 4 where a count is meant; 4.5 is an error naming the field."""
    for keys in _WHOLE:
        node = doc
        for k in keys[:-1]:
            node = node.get(k, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict) and isinstance(node.get(keys[-1]), float):
            value = node[keys[-1]]
            if value.is_integer():
                node[keys[-1]] = int(value)
            else:
                problems.error("$." + ".".join(keys), f"{value!r}: valid is a whole number")
    for name, spec in (doc.get("factors") or {}).items():
        if isinstance(spec, dict) and isinstance(spec.get("levels"), float) and spec["levels"].is_integer():
            spec["levels"] = int(spec["levels"])


def load(path: str | Path, check_cases: bool = True, build: bool = True,
         max_cases: int = designs.DEFAULT_MAX_CASES) -> Campaign:
    """Read a campaign file; ``InvalidSystem`` (with every problem) if it cannot run. A design of
    more than ``max_cases`` cases is refused before any case is made."""
    from ..api import check, load as load_system
    from ..records.mcap_logger import sha256_file

    path = Path(path)
    problems = Problems(path)
    doc, _ = read_json(path, problems, "a campaign file")
    for where in _non_finite(doc):
        problems.error(where, "NaN or Infinity: valid is a finite number")
    problems.raise_if_any()
    if isinstance(doc, dict):
        _whole_numbers(doc, problems)
    problems.raise_if_any()
    validator = jsonschema.Draft202012Validator(schema())
    for err in sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path)):
        problems.error(json_path(err.absolute_path), _schema_message(err))
    problems.raise_if_any()

    try:
        factor_list = designs.factors(doc["factors"])
        case_values = designs.cases(factor_list, doc["design"], max_cases)
    except designs.DesignError as err:
        problems.error(*_split(str(err)))
        problems.raise_if_any()

    system_file = (path.parent / doc["system"]).resolve()
    try:
        system = load_system(system_file)
        system = system.with_experiment(stop=doc.get("stop_time"), step=doc.get("step"),
                                        algorithm=doc.get("algorithm"))
        system = check(system, build=build)
    except InvalidSystem as err:
        for line in err.problems.errors:
            problems.error("$.system", line)
        problems.raise_if_any()

    systems = _variant_systems(path, system, factor_list, case_values, build, problems)
    problems.raise_if_any()
    # a target or a metric's signal is one of every system the cases run
    tables = [_variables(other) for other in systems.values()] or [_variables(system)]
    types = {k: v for k, v in tables[0].items() if all(t.get(k) == v for t in tables[1:])}
    recordable = {k for k, (t, c) in types.items() if c in ("input", "output", "local")
                  and t in ("Real", "Integer", "Boolean")}
    names = [f.name for f in factor_list]
    for name in names:
        if name in RESERVED_COLUMNS:
            problems.error(f"$.factors.{name}", f"{name!r} is a column of every result row; name the factor "
                           f"otherwise (reserved: {', '.join(RESERVED_COLUMNS)})")
    setters, used = {}, set()
    for target, value in doc.get("set", {}).items():
        where = f"$.set.{target}"
        if target not in types:
            comp = target.split(".", 1)[0]
            known = {k.split(".", 1)[0] for k in types}
            problems.error(where, f"{target!r} is not a variable of the system" +
                           ("" if comp in known else f" (components: {', '.join(sorted(known))})"))
            continue
        kind, causality = types[target]
        if causality not in ("parameter", "input"):
            problems.error(where, f"{target!r} has causality {causality}: only parameters and inputs take values")
            continue
        try:
            setters[target] = _setter(value, kind, names)
            used |= _uses(value, kind)
        except expressions.ExpressionError as err:
            problems.error(where, str(err))
    metric_specs = doc.get("metrics", [])
    seen = set()
    for i, spec in enumerate(metric_specs):
        if spec["name"] in seen:
            problems.error(f"$.metrics[{i}].name", f"metric name {spec['name']!r} is used twice")
        taken = set(RESERVED_COLUMNS) | set(names) | set(doc.get("set", {}))
        if spec["name"] in taken or spec["name"].split(".", 1)[0] in RESERVED_COLUMNS:
            problems.error(f"$.metrics[{i}].name", f"{spec['name']!r} is already a column of the result rows "
                           f"(a reserved column, a factor or a set target); name the metric otherwise")
        seen.add(spec["name"])
        try:
            metric_kinds.check(spec, f"$.metrics[{i}]", recordable)
        except metric_kinds.MetricError as err:
            problems.error(*_split(str(err)))
    problems.raise_if_any()

    fmu_sha = {c.name: sha256_file(c.fmu) for c in system.components}
    variant_sha = {v: {c.name: sha256_file(c.fmu) for c in other.components} for v, other in systems.items()}
    campaign = Campaign(path=path, name=doc["name"], document=doc, system=system, factors=factor_list,
                        design=doc["design"], set=doc.get("set", {}), metrics=metric_specs,
                        keep_logs=doc.get("keep_logs", "failed"), timeout_s=float(doc.get("timeout_s", DEFAULT_TIMEOUT_S)),
                        retries=int(doc.get("retries", DEFAULT_RETRIES)), fmu_sha256=fmu_sha,
                        systems=systems, variant_fmu_sha256=variant_sha)
    # a metric's label names it in reports only: changing it leaves the cases as they were
    computed = [{k: v for k, v in m.items() if k != "label"} for m in metric_specs]
    base = {"system": system.sha256, "fmus": fmu_sha, "metrics": computed,
            "experiment": [system.start, system.stop, system.step, system.algorithm]}
    for index, values in enumerate(case_values):
        params = {}
        for target, make in setters.items():
            try:
                params[target] = make(values)
            except expressions.ExpressionError as err:
                problems.error(f"$.set.{target}", f"case {index} ({_show(values)}): {err}")
        # A factor that no `set` uses (a replication) still makes its cases distinct.
        variant = _variant_name(factor_list, values)
        unused = {n: v for n, v in values.items() if n not in used and not _fills_of(factor_list, n)}
        content = {**base, "parameters": params, **({"factors": unused} if unused else {})}
        if variant:  # its FMUs and their parameters (a campaign without such a factor keeps its keys)
            other = systems[variant]
            content["variant"] = {"fmus": variant_sha[variant],
                                  "parameters": {c.name: c.parameters for c in other.components}}
        key = hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[:16]
        campaign.cases.append(Case(index=index, key=key, factors=values, parameters=params, variant=variant))
        if len(problems.errors) > 20:
            break
    problems.raise_if_any()
    if check_cases:
        check_every_case(campaign, problems)
    problems.raise_if_any()
    return campaign


def check_every_case(campaign: Campaign, problems: Problems) -> None:
    """Each case's parameters against the FMUs' model descriptions (types, ranges, finiteness)."""
    from ..systems.validate import check
    for case in campaign.cases:
        try:
            check(campaign.system_of(case).with_parameters(case.parameters))
        except InvalidSystem as err:
            first = err.problems.errors[0].split(": ", 1)[-1]
            problems.error(f"case {case.index} ({_show(case.factors)})", first)
            if len(problems.errors) > 20:
                problems.error("$", "more cases fail; stopped at 20")
                return


def _variables(system) -> dict:
    """component.variable -> (type, causality), from a checked system's model descriptions."""
    return {f"{c}.{v.name}": (v.type, v.causality) for c, md in system.descriptions.items()
            for v in md.modelVariables}


def _fills_of(factor_list, name: str) -> dict:
    return next((f.fills for f in factor_list if f.name == name), {})


def _variant_name(factor_list, values: dict) -> str:
    """The case's variant: its levels of the factors with "components" ("" when there are none)."""
    return ",".join(f"{f.name}={values[f.name]}" for f in factor_list if f.fills)


def _variant_systems(path: Path, system, factor_list, case_values, build: bool, problems: Problems) -> dict:
    """Each variant the cases use, checked: the system with the levels' FMUs filling their components
    (their files relative to the campaign file)."""
    from ..api import check
    out = {}
    for values in case_values:
        variant = _variant_name(factor_list, values)
        if not variant or variant in out:
            continue
        fills, where = {}, {}
        for f in (f for f in factor_list if f.fills):
            level = values[f.name]
            for component, spec in f.fills[level].items():
                at = f"$.factors.{f.name}.components.{level}.{component}"
                if component in fills:
                    problems.error(at, f"component {component!r} is filled by {where[component]} too: one factor "
                                       f"per component")
                fills[component] = ((path.parent / spec["fmu"]).resolve(), spec.get("parameters", {}))
                where[component] = at
        try:
            out[variant] = check(system.with_components(fills), build=build)
        except InvalidSystem as err:
            for line in err.problems.errors:
                problems.error(f"$.factors ({variant})", line)
    return out


def _setter(value, kind: str, factor_names: list[str]):
    """value -> function(factor values) -> the parameter's value for a case."""
    if isinstance(value, (bool, int, float)):
        return lambda values: value
    if kind == "String":
        expressions.render(value, {n: 0 for n in factor_names})  # check the fields now
        return lambda values: expressions.render(value, values)
    used = expressions.names(value)
    unknown = sorted(used - set(factor_names) - set(expressions.CONSTANTS))
    if unknown:
        raise expressions.ExpressionError(f"{value!r}: unknown name {', '.join(unknown)}; factors: {', '.join(factor_names)}")
    if kind in ("Integer", "Enumeration"):
        return lambda values: int(round(expressions.evaluate(value, _numeric(values))))
    if kind == "Boolean":
        return lambda values: bool(expressions.evaluate(value, _numeric(values)))
    return lambda values: expressions.evaluate(value, _numeric(values))


def _uses(value, kind: str) -> set[str]:
    """The factor names a set value reads."""
    if isinstance(value, (bool, int, float)):
        return set()
    if kind == "String":
        import re
        return {m.strip() for m in re.findall(r"\{([^{}]*)\}", value)}
    return expressions.names(value)


def _numeric(values: dict) -> dict:
    """The factors an expression can use: the numbers (and booleans, as 0 and 1)."""
    return {k: v for k, v in values.items() if isinstance(v, (int, float))}


def _show(values: dict) -> str:
    return ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items())


def _split(message: str) -> tuple[str, str]:
    where, _, rest = message.partition(": ")
    return (where, rest) if rest else ("$", message)


def _schema_message(err) -> str:
    if err.validator == "additionalProperties":
        allowed = sorted(err.schema.get("properties", {}))
        return f"{err.message}; valid keys: {', '.join(allowed)}"
    if err.validator == "enum":
        return f"{err.instance!r} is not one of {err.validator_value}"
    return err.message

