"""Metrics of one case, computed in the worker from the in-memory recording of the run.

Each metric of the campaign file has a ``kind``:

    final, min, max, mean, rms          of ``signal``
    iae                                 integral of |signal - reference| (reference optional)
    settling_time                       of ``signal`` to the final value of ``reference``, ``band``;
                                        never (inf) unless it then stays in the band to the window's
                                        end and at least ``hold`` after the entry (default 5 s)
    ripple                              peak to peak of ``signal`` (minus ``reference`` if given) over
                                        the window's last ``window`` (e.g. "16 s"): a steady ripple
    overshoot                           of ``signal`` past the final ``reference``, % of the step
    fraction_at_limit                   share of time with |signal| >= fraction * ``limit``
    total_variation                     sum of |changes| of ``signal``, in multiples of ``limit``

over the window [``after``, ``before``] (s; default the whole run). Quantities may carry a unit
("1 deg", "30 deg"); ``unit`` gives the metric's own ("deg"). Other packages add kinds through the
entry-point group ``orchestrator.campaign_metrics`` (a dict kind -> object with ``signals(spec)``
and ``compute(result, spec) -> float or {field: float}``), named "<group entry>.<kind>".
"""
from __future__ import annotations

import math
import re
from functools import lru_cache
from importlib.metadata import entry_points

import numpy as np

from ..analysis import DEFAULT_HOLD_S, integral, overshoot, ripple, settling_time, total_variation

UNITS = {"1": 1.0, "rad": 1.0, "deg": math.pi / 180.0, "rad/s": 1.0, "deg/s": math.pi / 180.0,
         "s": 1.0, "ms": 1e-3, "min": 60.0, "m": 1.0, "m/s": 1.0, "N": 1.0, "N.m": 1.0, "%": 0.01}
GENERIC = ("final", "min", "max", "mean", "rms", "iae", "settling_time", "ripple", "overshoot",
           "fraction_at_limit", "total_variation")
NEEDS_REFERENCE = ("settling_time", "overshoot")
NEEDS_BAND = ("settling_time",)
NEEDS_LIMIT = ("fraction_at_limit",)
NEEDS_WINDOW = ("ripple",)
TIME_UNITS = ("1", "s", "ms", "min")  # what a "hold" or a "window" may carry: it is a time
_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S*)\s*$")


class MetricError(ValueError):
    pass


def quantity(value, what: str, units: tuple[str, ...] = tuple(UNITS)) -> float:
    """A number, or a text "<number> <unit>" with a unit of ``units`` (of UNITS), in SI units."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise MetricError(f"{what} = {value!r}: valid is a finite number")
        return float(value)
    m = _QUANTITY.match(str(value))
    if not m:
        raise MetricError(f"{what} = {value!r}: expected a number with an optional unit, e.g. '1 deg'")
    number, unit = float(m.group(1)), m.group(2) or "1"
    if unit not in UNITS:
        raise MetricError(f"{what} = {value!r}: unknown unit {unit!r}; units: {', '.join(UNITS)}")
    if unit not in units:
        raise MetricError(f"{what} = {value!r}: {unit!r} is not a unit of this quantity; valid: a number "
                          f"or one of {', '.join(u for u in units if u != '1')}")
    return number * UNITS[unit]


def seconds(value, what: str) -> float:
    """A time: a number of seconds, or a text with a time unit ("5 s", "500 ms")."""
    return quantity(value, what, TIME_UNITS)


@lru_cache(maxsize=1)
def plugins() -> dict:
    """Metric kinds of other packages: "<entry name>.<kind>" -> object."""
    found = {}
    for ep in entry_points(group="orchestrator.campaign_metrics"):
        try:
            kinds = ep.load()
        except Exception:
            continue
        for kind, impl in kinds.items():
            found[f"{ep.name}.{kind}"] = impl
    return found


def check(spec: dict, where: str, known_signals=None) -> None:
    """Refuse a metric that cannot be computed, naming the field and what would be valid."""
    kind = spec["kind"]
    if kind not in GENERIC and kind not in plugins():
        raise MetricError(f"{where}.kind: {kind!r} is not a metric kind; kinds: "
                          f"{', '.join(GENERIC + tuple(plugins()))}")
    if kind in GENERIC:
        if "signal" not in spec:
            raise MetricError(f"{where}: a {kind} metric needs 'signal' (component.variable)")
        if kind in NEEDS_REFERENCE and "reference" not in spec:
            raise MetricError(f"{where}: a {kind} metric needs 'reference' (component.variable)")
        if kind in NEEDS_BAND and "band" not in spec:
            raise MetricError(f"{where}: a {kind} metric needs 'band', e.g. \"1 deg\"")
        if kind in NEEDS_LIMIT and "limit" not in spec:
            raise MetricError(f"{where}: a {kind} metric needs 'limit', e.g. \"30 deg\"")
        if kind in NEEDS_WINDOW and "window" not in spec:
            raise MetricError(f"{where}: a {kind} metric needs 'window', the trailing time, e.g. \"16 s\"")
        for key in ("band", "limit"):
            if key in spec:
                quantity(spec[key], f"{where}.{key}")
        if "unit" in spec and spec["unit"] not in UNITS:
            raise MetricError(f"{where}.unit: unknown unit {spec['unit']!r}; units: {', '.join(UNITS)}")
        if known_signals is not None:
            for key in ("signal", "reference"):
                if key in spec and spec[key] not in known_signals:
                    raise MetricError(f"{where}.{key}: {spec[key]!r} is not a recordable variable of the system "
                                      f"(an input, output or local Real, Integer or Boolean)")
    for key in ("hold", "window"):  # times, for the generic kinds and for other packages' kinds alike
        if key in spec:
            value = seconds(spec[key], f"{where}.{key}")
            if not (value >= 0 if key == "hold" else value > 0):
                raise MetricError(f"{where}.{key} = {spec[key]!r}: valid is a time "
                                  f"{'>= 0' if key == 'hold' else '> 0'}, e.g. \"5 s\"")
    if "after" in spec and "before" in spec and not spec["after"] < spec["before"]:
        raise MetricError(f"{where}: 'after' ({spec['after']}) must be before 'before' ({spec['before']})")


def signals(specs: list[dict]) -> list[str]:
    """Every signal the metrics read."""
    out = []
    for spec in specs:
        if spec["kind"] in GENERIC:
            out += [spec[k] for k in ("signal", "reference") if k in spec]
        else:
            out += list(plugins()[spec["kind"]].signals(spec))
    return list(dict.fromkeys(out))


def compute(result, specs: list[dict]) -> dict[str, float]:
    """Every metric of a finished (or failed) run; NaN where the run has no data for it."""
    out: dict[str, float] = {}
    for spec in specs:
        name = spec["name"]
        try:
            value = _one(result, spec)
        except (ValueError, IndexError, KeyError, ZeroDivisionError):
            value = math.nan
        if isinstance(value, dict):
            for field, v in value.items():
                out[f"{name}.{field}"] = float(v)
        else:
            out[name] = float(value)
    return out


def _window(result, spec):
    t = result.time
    a, b = spec.get("after", -math.inf), spec.get("before", math.inf)
    return (t >= a - 1e-9) & (t <= b + 1e-9)


def _one(result, spec):
    kind = spec["kind"]
    if kind not in GENERIC:
        return plugins()[kind].compute(result, spec)
    if len(result.time) == 0:
        return math.nan
    w = _window(result, spec)
    t, y = result.time[w], result[spec["signal"]][w]
    if len(t) == 0:
        return math.nan
    scale = UNITS[spec.get("unit", "1")]
    ref = result[spec["reference"]][w] if "reference" in spec else None
    if kind == "final":
        v = y[-1]
    elif kind == "min":
        v = np.min(y)
    elif kind == "max":
        v = np.max(y)
    elif kind == "mean":
        v = integral(t, y) / (t[-1] - t[0]) if t[-1] > t[0] else y[0]
    elif kind == "rms":
        v = math.sqrt(integral(t, y * y) / (t[-1] - t[0])) if t[-1] > t[0] else abs(y[0])
    elif kind == "iae":
        v = integral(t, np.abs(y - (ref if ref is not None else 0.0)))
    elif kind == "settling_time":
        hold = seconds(spec.get("hold", DEFAULT_HOLD_S), "hold")
        return settling_time(t, y, ref[-1], quantity(spec["band"], "band"), hold) / scale
    elif kind == "ripple":
        return ripple(t, y - (ref if ref is not None else 0.0), seconds(spec["window"], "window")) / scale
    elif kind == "overshoot":
        return overshoot(y, y[0], ref[-1])
    elif kind == "fraction_at_limit":
        limit = quantity(spec["limit"], "limit")
        return float(np.count_nonzero(np.abs(y) >= spec.get("fraction", 0.98) * limit) / len(y))
    elif kind == "total_variation":
        return total_variation(y, quantity(spec.get("limit", 1.0), "limit"))
    return float(v) / scale
