"""The campaign file: read, schema-checked, resolved into cases, every case checked against the
system's FMUs before any worker starts. Every problem names the file and the field."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import jsonschema

from ..errors import InvalidSystem, Problems
from ..systems.load import json_path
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

    def resolved(self) -> dict:
        """What campaign.json records: the file as written, its cases' count, the FMUs' hashes."""
        return {"file": str(self.path), "campaign": self.document, "cases": len(self.cases),
                "system": str(self.system.path), "system_sha256": self.system.sha256,
                "experiment": {"start": self.system.start, "stop": self.system.stop, "step": self.system.step,
                               "algorithm": self.system.algorithm},
                "fmu_sha256": self.fmu_sha256}


def load(path: str | Path, check_cases: bool = True, build: bool = True) -> Campaign:
    """Read a campaign file; ``InvalidSystem`` (with every problem) if it cannot run."""
    from ..api import check, load as load_system
    from ..records.mcap_logger import sha256_file

    path = Path(path)
    problems = Problems(path)
    try:
        text = path.read_text()
        doc = json.loads(text)
    except (OSError, UnicodeDecodeError) as err:
        problems.error("$", f"cannot read the file: {err}")
        problems.raise_if_any()
    except json.JSONDecodeError as err:
        problems.error(f"line {err.lineno} column {err.colno}", f"invalid JSON: {err.msg}")
        problems.raise_if_any()
    validator = jsonschema.Draft202012Validator(schema())
    for err in sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path)):
        problems.error(json_path(err.absolute_path), _schema_message(err))
    problems.raise_if_any()

    try:
        factor_list = designs.factors(doc["factors"])
        case_values = designs.cases(factor_list, doc["design"])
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

    types = {f"{c}.{v.name}": (v.type, v.causality) for c, md in system.descriptions.items()
             for v in md.modelVariables}
    recordable = {k for k, (t, c) in types.items() if c in ("input", "output", "local")
                  and t in ("Real", "Integer", "Boolean")}
    names = [f.name for f in factor_list]
    setters = {}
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
        except expressions.ExpressionError as err:
            problems.error(where, str(err))
    metric_specs = doc.get("metrics", [])
    seen = set()
    for i, spec in enumerate(metric_specs):
        if spec["name"] in seen:
            problems.error(f"$.metrics[{i}].name", f"metric name {spec['name']!r} is used twice")
        seen.add(spec["name"])
        try:
            metric_kinds.check(spec, f"$.metrics[{i}]", recordable)
        except metric_kinds.MetricError as err:
            problems.error(*_split(str(err)))
    problems.raise_if_any()

    fmu_sha = {c.name: sha256_file(c.fmu) for c in system.components}
    campaign = Campaign(path=path, name=doc["name"], document=doc, system=system, factors=factor_list,
                        design=doc["design"], set=doc.get("set", {}), metrics=metric_specs,
                        keep_logs=doc.get("keep_logs", "failed"), timeout_s=float(doc.get("timeout_s", DEFAULT_TIMEOUT_S)),
                        retries=int(doc.get("retries", DEFAULT_RETRIES)), fmu_sha256=fmu_sha)
    base = {"system": system.sha256, "fmus": fmu_sha, "metrics": metric_specs,
            "experiment": [system.start, system.stop, system.step, system.algorithm]}
    for index, values in enumerate(case_values):
        params = {}
        for target, make in setters.items():
            try:
                params[target] = make(values)
            except expressions.ExpressionError as err:
                problems.error(f"$.set.{target}", f"case {index} ({_show(values)}): {err}")
        key = hashlib.sha256(json.dumps({**base, "parameters": params}, sort_keys=True, default=str)
                             .encode()).hexdigest()[:16]
        campaign.cases.append(Case(index=index, key=key, factors=values, parameters=params))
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
            check(campaign.system.with_parameters(case.parameters))
        except InvalidSystem as err:
            first = err.problems.errors[0].split(": ", 1)[-1]
            problems.error(f"case {case.index} ({_show(case.factors)})", first)
            if len(problems.errors) > 20:
                problems.error("$", "more cases fail; stopped at 20")
                return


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

