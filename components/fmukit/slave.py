"""The FMI 2.0 co-simulation slave of a plain Python model, on pythonfmu's Fmi2Slave.

A subclass declares its variables once, in ``VARIABLES`` (components/fmukit/variables.py); this
module turns that table into pythonfmu variables and completes the modelDescription that pythonfmu
leaves bare (units and ``UnitDefinitions``, display units, min/max, output dependencies, initial
unknowns, default experiment). Bad parameters are refused in ``exit_initialization_mode`` (the
model's ValueError, or a value outside the declared range) and non-finite inputs in ``do_step``,
each with a log message that names the variable and what would be valid; the outputs keep their
last good values, so a host never reads NaN. It knows no vehicle.
"""
from __future__ import annotations

import math
from math import isfinite
from pathlib import Path
from typing import ClassVar
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Slave, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from .table import FMI2_ERROR, variable_table
from .variables import CALCULATED, UNITS, Var, range_text
from .workarounds import has_native_layer

# what an instance reports it runs: the bundled package (the FMU's copy, not another FMU's) and its folder
CODE_ORIGIN = f"{__package__.partition('.')[0]}:{Path(__file__).resolve().parents[1]}"


class FmuRefusal(RuntimeError):
    """Raised to make the FMI call fail after the reason has been logged (no status shim)."""


class ModelSlave(Fmi2Slave):
    """Base of every FMU here: registers VARIABLES, checks parameters and inputs, logs refusals."""

    VARIABLES: ClassVar[tuple[Var, ...]] = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cls = type(self)
        table = cls.__dict__.get("_table")  # this class's own, not a base class's
        if table is None:
            table = cls._table = variable_table(cls, retunes=cls.retune is not ModelSlave.retune)
        self.vars = table.vars  # shared: nothing changes a variable after the class made it
        self.__dict__.update(table.starts)
        self.model = None
        self._shimmed = has_native_layer(kwargs.get("resources"))
        self.code_origin = CODE_ORIGIN
        self._attributes = table.attributes
        self._inputs, self._input_values, self._real_parameters = table.inputs, table.input_values, table.real_parameters
        self._step_results, self._result_values = table.real_results, table.real_result_values
        self._tunables, self._tunable_values = table.tunables, table.tunable_values
        self._tuned = None  # the tunables' values the model runs with
        self._shimmed_store = False
        # Strings always reach Python (the native store holds numbers only): which ones the host
        # set, so that a model can tell "given equal to the default" from "not given".
        self.strings_set_by_host: set[str] = set()

    def register_variable(self, var, nested: bool = True):
        raise TypeError(f"{type(self).__name__}: declare variable {var.name!r} in VARIABLES (the variables "
                        f"of a ModelSlave are made once per class)")

    # --- what each FMU provides -------------------------------------------------------------
    def make_model(self):
        """Build the plain-Python model from the parameters; raise ValueError (a refusal: its message is logged) if invalid."""
        raise NotImplementedError

    def step(self, t: float, h: float) -> None:
        """Advance the model from t to t + h with the current inputs and publish its outputs."""
        raise NotImplementedError

    def retune(self, changed: dict[str, float]) -> None:
        """Give the model the tunable parameters in ``changed`` (FMU name -> new value, checked
        finite and in range); raise ValueError if the model refuses one."""
        raise NotImplementedError

    def publish(self, values: dict[str, float]) -> None:
        self.__dict__.update(values)  # the variables are plain attributes (pythonfmu's default getter)

    # --- FMI ------------------------------------------------------------------------------------
    def refuse(self, message: str) -> bool:
        """Log why the call fails and make it fail with fmi2Error; returns False for doStep."""
        self.log(f"{self.instance_name}: {message}", Fmi2Status.error)
        self.fmi_status = FMI2_ERROR
        if not self._shimmed:
            raise FmuRefusal(message)
        return False

    def exit_initialization_mode(self):
        for name in self._real_parameters:
            value = getattr(self, name)
            if not math.isfinite(value):
                return self.refuse(f"parameter '{name}' = {value!r} is invalid: valid is a finite number")
        try:
            self.model = self.make_model()
        except ValueError as err:
            self.model = None
            return self.refuse(str(err))
        self._last_good = [getattr(self, n) for n in self._step_results]  # what a diverged step restores
        self._tuned = self._tunable_values(self.__dict__)

    def _take_tunables(self, current_time: float) -> bool:
        """A host set a tunable parameter since the last step: check it and retune the model."""
        now = self._tunable_values(self.__dict__)
        specs = {v.name: v for v in type(self).VARIABLES}
        changed = {}
        for name, old, new in zip(self._tunables, self._tuned, now):
            if new == old:
                continue
            spec = specs[name]
            if not (isinstance(new, (int, float)) and isfinite(new)) or (spec.min is not None and new < spec.min) \
                    or (spec.max is not None and new > spec.max):
                return self.refuse(f"tunable parameter '{name}' = {new!r} set before t = {current_time:g} s is "
                                   f"invalid: valid is a finite number{range_text(spec)}; the step was not taken")
            changed[name] = float(new)
        try:
            self.retune(changed)
        except ValueError as err:
            return self.refuse(f"{err} (set before t = {current_time:g} s); the step was not taken")
        self._tuned = now
        return True

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.model is None:
            return self.refuse("doStep without a successful exitInitializationMode")
        d = self.__dict__
        if not isfinite(sum(self._input_values(d))):  # one test for all; then which one
            for name in self._inputs:
                value = d[name]
                if not isfinite(value):
                    return self.refuse(f"input '{name}' = {value!r} at t = {current_time:g} s is invalid: "
                                       f"valid is a finite number; the step was not taken")
        if not (step_size > 0.0 and isfinite(step_size)):
            return self.refuse(f"step size {step_size!r} is invalid: valid is a finite number > 0")
        if self._tunables and self._tunable_values(d) != self._tuned and not self._take_tunables(current_time):
            return False
        self.step(current_time, step_size)
        results = self._result_values(d)
        # one test for all of them (a sum of huge finite values may overflow: then look at each)
        if isfinite(sum(results)) or all(isfinite(v) for v in results):
            self._last_good = results
            return results if self._shimmed_store else True  # the values, for the native layer's store
        return self.diverged(current_time, next(i for i, v in enumerate(results) if not isfinite(v)), self._last_good)

    # The native layer makes do_step's tests itself, on its doubles (fmi2_python.c, checked_step):
    # the inputs and the step size before step_values, the values it returns after, and a value
    # that is not finite it hands to diverged. The messages stay here, in one place.
    def step_values(self, current_time: float, step_size: float):
        """do_step without its tests: the step, and the values the layer's store takes."""
        if self.model is None:
            return self.do_step(current_time, step_size)
        d = self.__dict__
        if self._tunables and self._tunable_values(d) != self._tuned and not self._take_tunables(current_time):
            return False
        self.step(current_time, step_size)
        return self._result_values(d)

    def diverged(self, current_time: float, index: int, last_good) -> bool:
        """Refuse the step that made the value ``index`` of the step's values not finite; the host
        keeps reading ``last_good``, the values before it."""
        d, names = self.__dict__, self._step_results
        bad = names[index]
        value = d[bad]
        self._last_good = last_good
        d.update(zip(names, last_good))
        return self.refuse(f"the step from t = {current_time:g} s made '{bad}' = {value!r}: the model "
                           f"diverged (check its parameters); the step was not taken")

    # --- values ---------------------------------------------------------------------------
    def fmi_value_layout(self) -> tuple[tuple, bytes, tuple, tuple, bytes]:
        """For the native layer's value store (native/fmi2_python.c): per value
        reference its attribute and kind (b"R", b"I", b"B"; b"-" for a String, which stays a
        call), the value references a step may change (outputs and locals), the Real inputs
        a step needs finite (the layer tests them, and then calls step_values), and per value
        reference in which states a host may set it (``_settable``). With it the host's
        fmi2Get*/fmi2Set* are C alone; the attributes stay the model's values."""
        table = self._table
        # From now on a step returns these values, in this order, to the layer (no look-ups there)
        self._step_results, self._result_values = table.layout_results, table.layout_result_values
        self._shimmed_store = True  # (exitInitializationMode takes the first last-good values)
        return table.layout

    # The variables are plain attributes, read and written by name per type; a reference of
    # another type or none falls back to pythonfmu, which raises the TypeError (or KeyError) it
    # always did, before it would touch a variable's getter.
    def get_real(self, vrs):
        d, names = self.__dict__, self._attributes[Real]
        try:
            return [d[names[vr]] for vr in vrs]
        except KeyError:
            return super().get_real(vrs)

    def set_real(self, vrs, values):
        self._set(Real, vrs, values, super().set_real)

    def get_integer(self, vrs):
        return self._get(Integer, int, vrs, super().get_integer)

    def set_integer(self, vrs, values):
        self._set(Integer, vrs, values, super().set_integer)

    def get_boolean(self, vrs):
        return self._get(Boolean, bool, vrs, super().get_boolean)

    def set_boolean(self, vrs, values):
        self._set(Boolean, vrs, values, super().set_boolean)

    def get_string(self, vrs):
        return self._get(String, str, vrs, super().get_string)

    def set_string(self, vrs, values):
        self._set(String, vrs, values, super().set_string)

    def _get(self, kind, cast, vrs, refuse):
        d, names = self.__dict__, self._attributes[kind]
        try:
            return [cast(d[names[vr]]) for vr in vrs]
        except KeyError:
            return refuse(vrs)

    def _set(self, kind, vrs, values, refuse):
        d, names = self.__dict__, self._attributes[kind]
        vrs, values = list(vrs), list(values)
        try:
            attributes = [names[vr] for vr in vrs]  # all checked before any is written
        except KeyError:
            return refuse(vrs, values)
        d.update(zip(attributes, values))
        if kind is String:
            self.strings_set_by_host.update(attributes)

    def _get_fmu_state(self):
        d = self.__dict__
        return {v.name: d[v.local_name] for v in self.vars.values()}

    def _set_fmu_state(self, state):
        self.__dict__.update(state)

    # --- modelDescription -------------------------------------------------------------------
    def to_xml(self, model_options=None) -> Element:
        root = super().to_xml(model_options or {})
        used = sorted({s.unit for s in self.VARIABLES if s.kind is float})
        units = Element("UnitDefinitions")
        for name in used:
            exponents, display = UNITS[name]
            unit = SubElement(units, "Unit", name=name)
            SubElement(unit, "BaseUnit", {k: str(v) for k, v in exponents.items()})
            for dname, factor in display.items():
                SubElement(unit, "DisplayUnit", name=dname, factor=f"{factor:.16g}")
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)

        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        for unknown in outputs if outputs is not None else ():
            # Outputs change only in doStep: no direct feedthrough from any input.
            unknown.set("dependencies", "")
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        calc = [s for s in self.VARIABLES if s.causality == CALCULATED]
        if calc:
            initial = SubElement(structure, "InitialUnknowns")
            for spec in calc:
                SubElement(initial, "Unknown", index=str(index[spec.name]))
        return root
