"""A ModelSlave class's variables made once per class: each ``Var`` as pythonfmu's variable with
its unit, range and display unit (``_UnitReal``), the value references, which attribute each reads,
the start values, and the layout the native layer's value store takes (which variables a step
changes, which a host may set in which state)."""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real, String

from .variables import CALCULATED, INPUT, LOCAL, OUTPUT, PARAMETER, UNITS, Var, values_of

_CAUSALITY = {PARAMETER: Fmi2Causality.parameter, INPUT: Fmi2Causality.input,
              OUTPUT: Fmi2Causality.output, LOCAL: Fmi2Causality.local,
              CALCULATED: Fmi2Causality.calculatedParameter}


class _UnitReal(Real):
    """pythonfmu's Real with the unit, display unit and range it cannot write itself."""

    def __init__(self, spec: Var, **kwargs):
        super().__init__(spec.name, **kwargs)
        self.spec = spec

    def to_xml(self) -> Element:
        node = super().to_xml()
        real = node.find("Real")
        spec = self.spec
        if spec.unit is not None:
            real.set("unit", spec.unit)
            display = UNITS[spec.unit][1]
            if display:
                real.set("displayUnit", next(iter(display)))
        if spec.min is not None:
            real.set("min", repr(float(spec.min)))  # repr: the exact double back
        if spec.max is not None:
            real.set("max", repr(float(spec.max)))
        return node


def _fmi_variable(spec: Var):
    causality = _CAUSALITY[spec.causality]
    kw: dict[str, Any] = {"causality": causality, "description": spec.description or None}
    if spec.causality == PARAMETER:
        kw["variability"] = Fmi2Variability.tunable if spec.tunable else Fmi2Variability.fixed
    elif spec.causality == CALCULATED:
        kw["variability"] = Fmi2Variability.fixed
        kw["initial"] = Fmi2Initial.calculated
    elif spec.causality in (OUTPUT, LOCAL):
        kw["initial"] = Fmi2Initial.exact
        if spec.kind is not float:
            kw["variability"] = Fmi2Variability.discrete
    elif spec.kind is not float:
        kw["variability"] = Fmi2Variability.discrete
    if spec.kind is float:
        if spec.unit not in UNITS:
            raise ValueError(f"variable {spec.name}: unit {spec.unit!r} is not in UNITS")
        return _UnitReal(spec, **kw)
    return {bool: Boolean, int: Integer, str: String}[spec.kind](spec.name, **kw)


FMI2_OK, FMI2_ERROR = 0, 3
STATUS_VARIABLE = "fmi_status"  # value reference 0 in every FMU here; the status shim reads it


def _unbound(*args):
    raise RuntimeError("a ModelSlave reads and writes its variables as attributes (ModelSlave.get_real and "
                       "the others); its pythonfmu variables carry no getter or setter")


@dataclass(frozen=True)
class VariableTable:
    """What every instance of one ModelSlave class shares: its pythonfmu variables (value reference
    -> variable, made once per class), each variable's attribute per type, the start values, and
    the names the checks read. Per instance, pythonfmu's register_variable makes two closures a
    variable that hold the instance: 180 variables and a reference cycle each per case of a
    campaign, left to the cyclic garbage collector."""
    vars: OrderedDict
    attributes: dict      # kind -> {value reference: attribute}
    starts: dict          # attribute -> start value
    inputs: tuple         # the Real inputs, checked before a step
    input_values: Any     # their values out of an instance's __dict__ (values_of)
    real_parameters: tuple
    tunables: tuple       # the tunable parameters, compared before each step
    tunable_values: Any
    # what a step changes, checked after it and, for the native layer, returned to it: the Real
    # outputs and locals (pythonfmu's binary), or every output and local in the layer's order
    # (layout_results) once it asked for fmi_value_layout; each with its values_of
    real_results: tuple
    real_result_values: Any
    layout: tuple         # fmi_value_layout's answer
    layout_results: tuple
    layout_result_values: Any


def _value_layout(table: OrderedDict) -> tuple[tuple, bytes, tuple, tuple, bytes]:
    names, kinds = [], bytearray()
    for vr in range(len(table)):
        v = table[vr]
        kinds += b"R" if isinstance(v, Real) else b"I" if isinstance(v, Integer) else \
            b"B" if isinstance(v, Boolean) else b"-"
        names.append(v.local_name)
    changed = tuple(vr for vr, v in table.items() if kinds[vr:vr + 1] != b"-"
                    and v.causality in (Fmi2Causality.output, Fmi2Causality.local))
    checked = tuple(vr for vr, v in table.items() if kinds[vr:vr + 1] == b"R" and v.causality == Fmi2Causality.input)
    return tuple(names), bytes(kinds), changed, checked, bytes(_settable(table[vr]) for vr in range(len(table)))


# When FMI 2.0 lets a host set a variable (co-simulation state machine, the table of section 4.2.4):
# in the instantiated state if its variability is not constant and its initial exact or approx; in
# initialization mode if initial is exact or it is an input; in step mode if it is an input or a
# tunable parameter. Bits 1, 2, 4 of the layout's fifth item; the native layer refuses the rest.
SET_INSTANTIATED, SET_INITIALIZING, SET_STEPPING = 1, 2, 4


def _settable(v) -> int:
    if v.variability == Fmi2Variability.constant:  # (pythonfmu 0.7 has no independent causality)
        return 0
    if v.causality == Fmi2Causality.input:
        return SET_INSTANTIATED | SET_INITIALIZING | SET_STEPPING
    initial = v.initial if v.initial is not None else (
        Fmi2Initial.exact if v.causality == Fmi2Causality.parameter else Fmi2Initial.calculated)
    bits = (SET_INSTANTIATED if initial in (Fmi2Initial.exact, Fmi2Initial.approx) else 0) | \
        (SET_INITIALIZING if initial == Fmi2Initial.exact else 0)
    if v.causality == Fmi2Causality.parameter and v.variability == Fmi2Variability.tunable:
        bits |= SET_STEPPING
    return bits


def variable_table(cls, retunes: bool) -> VariableTable:
    status = Integer(STATUS_VARIABLE, causality=Fmi2Causality.local, variability=Fmi2Variability.discrete,
                     initial=Fmi2Initial.exact, description="FMI status of this instance: 0 ok, 3 error "
                                                            "(a parameter or an input was refused)")
    origin = String("code_origin", causality=Fmi2Causality.local, variability=Fmi2Variability.fixed,
                    initial=Fmi2Initial.calculated, description="Package and folder of the code this instance runs")
    variables = [status, *(_fmi_variable(spec) for spec in cls.VARIABLES), origin]
    table = OrderedDict()
    for vr, var in enumerate(variables):  # as Fmi2Slave.register_variable numbers them
        var.value_reference = vr
        var.getter = var.setter = _unbound
        table[vr] = var
    specs = cls.VARIABLES
    inputs = tuple(s.name for s in specs if s.causality == INPUT and s.kind is float)
    tunables = tuple(s.name for s in specs if s.causality == PARAMETER and s.tunable)
    if tunables and not retunes:
        raise TypeError(f"{cls.__name__}: tunable parameters {', '.join(tunables)} need a retune() method")
    real_results = tuple(s.name for s in specs if s.causality in (OUTPUT, LOCAL) and s.kind is float)
    layout = _value_layout(table)
    layout_results = tuple(layout[0][vr] for vr in layout[2])
    return VariableTable(
        vars=table,
        attributes={kind: {vr: v.local_name for vr, v in table.items() if isinstance(v, kind)}
                    for kind in (Real, Integer, Boolean, String)},
        starts={STATUS_VARIABLE: FMI2_OK, **{spec.name: spec.start for spec in specs}},
        inputs=inputs, input_values=values_of(inputs),
        real_parameters=tuple(s.name for s in specs if s.causality == PARAMETER and s.kind is float),
        tunables=tunables, tunable_values=values_of(tunables),
        real_results=real_results, real_result_values=values_of(real_results),
        layout=layout, layout_results=layout_results, layout_result_values=values_of(layout_results))
