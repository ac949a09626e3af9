"""A model's FMI variables, declared once each: ``Var`` (name, causality, start, unit, meaning,
range), the SI units the modelDescription defines, and the variables read from a model's parameter
dataclass.

A dataclass field declares a parameter when its metadata carries a ``description``; the other keys
are ``unit``, ``name`` (the parameter's name outside Python, when the field's is a keyword),
``min``, ``max`` (inclusive) and ``tunable``. ``parameters_of`` makes the variables of such fields
and ``construct`` builds the dataclass back from an instance's values, so that a parameter is
written in one place: its field. Nothing here knows a vehicle.
"""
from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from operator import itemgetter
from typing import Any

DEG = 180.0 / math.pi
# unit name -> (SI base-unit exponents, display units {name: factor})
UNITS: dict[str, tuple[dict[str, int], dict[str, float]]] = {
    "1": ({}, {}),
    "s": ({"s": 1}, {}),
    "1/s": ({"s": -1}, {}),
    "m": ({"m": 1}, {}),
    "m/s": ({"m": 1, "s": -1}, {}),
    "rad": ({"rad": 1}, {"deg": DEG}),
    "rad/s": ({"rad": 1, "s": -1}, {"deg/s": DEG}),
    "rad/s2": ({"rad": 1, "s": -2}, {"deg/s2": DEG}),
    "rad.s": ({"rad": 1, "s": 1}, {"deg.s": DEG}),
    "1/rad": ({"rad": -1}, {"1/deg": 1.0 / DEG}),
    "s2/m2": ({"s": 2, "m": -2}, {}),
    "kg/m3": ({"kg": 1, "m": -3}, {}),
    "kg.m": ({"kg": 1, "m": 1}, {}),
    "kg.m2": ({"kg": 1, "m": 2}, {}),
    "kg/rad": ({"kg": 1, "rad": -1}, {}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, {}),
    "N.m/rad": ({"kg": 1, "m": 2, "s": -2, "rad": -1}, {}),
    "N.m/(rad.s)": ({"kg": 1, "m": 2, "s": -3, "rad": -1}, {}),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, {}),
    "1/(N.m)2": ({"kg": -2, "m": -4, "s": 4}, {}),
}

PARAMETER, INPUT, OUTPUT, LOCAL, CALCULATED = "parameter", "input", "output", "local", "calculated"


@dataclass(frozen=True)
class Var:
    """One FMU variable: the single place its name, unit, meaning and range are written."""
    name: str
    causality: str
    start: Any
    unit: str | None = None
    description: str = ""
    min: float | None = None
    max: float | None = None
    # a parameter a host may set between steps (FMI variability "tunable"); the FMU class's
    # retune() takes the new value at the next step
    tunable: bool = False

    @property
    def kind(self) -> type:
        return type(self.start)


def param(name, start, unit=None, description="", **kw) -> Var:
    return Var(name, PARAMETER, start, unit, description, **kw)


def inp(name, start, unit=None, description="", **kw) -> Var:
    return Var(name, INPUT, start, unit, description, **kw)


def out(name, start, unit=None, description="", **kw) -> Var:
    return Var(name, OUTPUT, start, unit, description, **kw)


def local(name, start, unit=None, description="", **kw) -> Var:
    return Var(name, LOCAL, start, unit, description, **kw)


def calculated(name, start, unit=None, description="", **kw) -> Var:
    return Var(name, CALCULATED, start, unit, description, **kw)


# FMI 2.0 min/max are inclusive: "> 0" is declared as min = the smallest positive double.
POSITIVE = sys.float_info.min
GT0, GE0, LE0 = {"min": POSITIVE}, {"min": 0.0}, {"max": 0.0}


def declared_fields(params_class) -> tuple[dataclasses.Field, ...]:
    """The fields of a parameter dataclass that declare a parameter (metadata with a description)."""
    return tuple(f for f in dataclasses.fields(params_class) if "description" in f.metadata)


def outside_name(f: dataclasses.Field, rename=None) -> str:
    name = f.metadata.get("name") or f.name
    return rename(name) if rename else name


def parameters_of(params_class, only: tuple[str, ...] | None = None, rename=None, prefix: str = "",
                  defaults=None) -> tuple[Var, ...]:
    """The parameters a dataclass declares, as variables: each field's default (or ``defaults``'
    value, an instance), unit, description (after ``prefix``), range and tunability. ``only``: these
    fields, in this order; ``rename``: a function of the declared name giving the variable's."""
    fields = {f.name: f for f in declared_fields(params_class)}
    chosen = [fields[n] for n in only] if only is not None else list(fields.values())
    instance = defaults if defaults is not None else params_class()
    out = []
    for f in chosen:
        m = f.metadata
        out.append(Var(outside_name(f, rename), PARAMETER, getattr(instance, f.name), m["unit"],
                       prefix + m["description"], min=m["min"], max=m["max"], tunable=m["tunable"]))
    return tuple(out)


def construct(params_class, values, only: tuple[str, ...] | None = None, rename=None, **given):
    """``params_class`` built from ``values`` (an object with the variables as attributes, such as
    a slave): each declared field (of ``only``) from its variable, unless ``given`` gives it; the
    rest from ``given`` or their defaults."""
    fields = [f for f in declared_fields(params_class) if (only is None or f.name in only) and f.name not in given]
    kwargs = {f.name: _plain(getattr(values, outside_name(f, rename)), f) for f in fields}
    return params_class(**kwargs, **given)


def _plain(value, f: dataclasses.Field):
    """A Boolean variable as a bool (FMI hands 0/1 through some hosts)."""
    return bool(value) if isinstance(f.default, bool) else value


def field_names(params_class, values: dict) -> dict:
    """{variable name: value} as {field name: value} (``lambda`` -> ``lam``)."""
    by_outside = {outside_name(f): f.name for f in declared_fields(params_class)}
    return {by_outside.get(name, name): value for name, value in values.items()}


def range_text(spec: Var) -> str:
    low = "" if spec.min is None else f" >= {spec.min:g}" if spec.min != POSITIVE else " > 0"
    high = "" if spec.max is None else f" <= {spec.max:g}"
    return f",{low}{' and' if low and high else ''}{high}" if low or high else ""


def values_of(names: tuple[str, ...]):
    """A function of an instance's __dict__ giving the values of ``names`` as a tuple, in C
    (operator.itemgetter; a list comprehension costs a Python frame at every step)."""
    if not names:
        return lambda d: ()
    if len(names) == 1:
        name = names[0]
        return lambda d: (d[name],)
    return itemgetter(*names)


