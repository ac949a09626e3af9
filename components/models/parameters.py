"""How a model declares a parameter: once, as a dataclass field whose metadata carries its unit,
meaning and valid range beside its default.

    lam: float = parameter(1.0, "1/s", "Sliding surface slope: s = e_dot + lambda e", name="lambda",
                           min=POSITIVE, tunable=True)

Everything else derives from the field: ``check_ranges`` refuses a value outside the range (naming
the parameter), and the FMU's variable table and the model's construction are read from the
dataclass (components/fmukit/variables.py, ``parameters_of`` and ``construct``). The metadata keys
are that module's: ``unit``, ``description``, ``name`` (the parameter's name outside Python, when
the field's is a keyword such as ``lambda``), ``min``, ``max`` (inclusive), ``tunable`` (a host may
change it between steps; the model's ``retune`` takes it). Nothing here imports FMI.
"""
from __future__ import annotations

import dataclasses
import math
import sys

POSITIVE = sys.float_info.min  # "> 0" as an inclusive lower bound: the smallest positive double
GT0, GE0, LE0 = {"min": POSITIVE}, {"min": 0.0}, {"max": 0.0}  # the ranges most parameters have


class ParameterError(ValueError):
    """A parameter outside its valid range; the message names it and the range."""

    def __init__(self, name: str, value, valid: str):
        super().__init__(f"parameter '{name}' = {value!r} is invalid: valid is {valid}")
        self.name, self.value, self.valid = name, value, valid

    def __reduce__(self):  # whole across processes (a worker's refusal reaches the caller)
        return (ParameterError, (self.name, self.value, self.valid))

    def renamed(self, name: str) -> "ParameterError":
        """The same refusal under the name the FMU gives the parameter."""
        return ParameterError(name, self.value, self.valid)


def parameter(default, unit: str | None, description: str, *, name: str | None = None, min: float | None = None,
              max: float | None = None, tunable: bool = False):
    """A dataclass field declaring a model parameter (see the module's docstring)."""
    metadata = {"unit": unit, "description": description, "name": name, "min": min, "max": max,
                "tunable": tunable}
    return dataclasses.field(default=default, metadata=metadata)


def declared(params_class) -> tuple[dataclasses.Field, ...]:
    """The fields of ``params_class`` declared with ``parameter``."""
    return tuple(f for f in dataclasses.fields(params_class) if "description" in f.metadata)


def outside_name(f: dataclasses.Field) -> str:
    """The parameter's name outside Python (the FMU's): ``name`` if given, else the field's."""
    return f.metadata.get("name") or f.name


def valid_range(low: float | None, high: float | None) -> str:
    """A declared range as a refusal says it: "> 0", ">= 0", "<= 0", "in [a, b]"."""
    if low is not None and high is not None:
        return f"in [{'0+' if low == POSITIVE else f'{low:g}'}, {high:g}]"
    if low is not None:
        return "> 0" if low == POSITIVE else f">= {low:g}"
    return f"<= {high:g}"


def check_ranges(params) -> None:
    """Refuse (ParameterError) a declared number that is not finite or is outside its range."""
    for f in declared(type(params)):
        value = getattr(params, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        low, high = f.metadata["min"], f.metadata["max"]
        if not math.isfinite(value):
            raise ParameterError(outside_name(f), value, "a finite number")
        if (low is not None and value < low) or (high is not None and value > high):
            raise ParameterError(outside_name(f), value, valid_range(low, high))


class Retunable:
    """A model whose parameters ``self.p`` (a dataclass with ``validate``) a host may change between
    steps, the tunable ones of its FMU; its state is kept."""

    def retune(self, **changes) -> None:
        """The new values from the next step on; ParameterError, and nothing changed, if invalid."""
        params = dataclasses.replace(self.p, **changes)
        params.validate()
        self.p = params
