"""The reference FMU (components/models/reference.py): heading and speed profiles, the reference
filter or the planned fastest turn."""
from __future__ import annotations

import math

from ..fmukit.variables import construct, inp, out, param, parameters_of
from ..models.physics import ParameterError
from ..models.planner import PlannerParameters
from ..models.reference import (REFERENCE_MODELS, Profile, ReferenceGenerator, ReferenceModelParameters,
                                ReferenceParameters)
from .common import AuvSlave, nominal_model, nominal_model_variables

NOMINAL = ("m33", "N_ur", "N_rr", "N_uud", "b0", "alpha", "delta_max", "delta_rate_max", "u_bow_max",
           "u_bow_rate_max")

# The Reference's profiles as numbers, beside its text tables: some FMI 2.0 tools pass no String
# parameter to an FMU (OMSimulator, docs/interop.md), so an exported system gives them this way.
TABLE_POINTS = 16
# prefix -> (its text table, the unit of its values, what it is, the text's value in that unit)
TABLES = {"heading": ("heading_table_deg", "rad", "Desired heading", math.pi / 180.0),
          "speed": ("speed_table", "m/s", "Commanded speed", 1.0)}


def table_variables(prefix: str) -> tuple:
    text, unit, what, _ = TABLES[prefix]
    return (param(f"{prefix}_points", 0, None, f"{what} profile as numbers: the breakpoints used of "
                  f"{prefix}_time_k, {prefix}_value_k (1..{TABLE_POINTS}); 0: the text table {text}",
                  min=0, max=TABLE_POINTS),
            *(param(f"{prefix}_time_{k}", 0.0, "s", f"{what} profile: time of breakpoint {k}")
              for k in range(1, TABLE_POINTS + 1)),
            *(param(f"{prefix}_value_{k}", 0.0, unit, f"{what} profile: value of breakpoint {k}")
              for k in range(1, TABLE_POINTS + 1)))


def portable_reference_parameters(parameters: dict) -> dict:
    """A Reference's parameters without Strings, for tools that pass none: each text table as its
    numeric twin, each text choice as its Boolean; what has no twin (a table longer than
    TABLE_POINTS) is left as it is."""
    out = dict(parameters)
    for prefix, (text, _, _, scale) in TABLES.items():
        if isinstance(out.get(text), str):
            profile = Profile.parse(out[text], text, scale=scale)  # the same doubles the FMU makes of it
            if len(profile.times) <= TABLE_POINTS:
                del out[text]
                out[f"{prefix}_points"] = len(profile.times)
                for k, (t, v) in enumerate(zip(profile.times, profile.values), 1):
                    out[f"{prefix}_time_{k}"], out[f"{prefix}_value_{k}"] = t, v
        choice = out.get(f"{prefix}_interpolation")
        if choice in ("previous", "linear"):
            del out[f"{prefix}_interpolation"]
            out[f"{prefix}_linear"] = choice == "linear"
    if out.get("reference_model") in REFERENCE_MODELS:
        out["planned_reference"] = out.pop("reference_model") == "planned"
    return out


class Reference(AuvSlave):
    description = ("Heading and speed reference from profile tables, with an optional third-order "
                   "reference model (Fossen) limiting the desired yaw rate and acceleration")
    VARIABLES = (
        *parameters_of(ReferenceParameters),
        *table_variables("heading"),
        *table_variables("speed"),
        param("heading_linear", False, None, "Interpolate the heading linearly (heading_interpolation = 'linear')"),
        param("speed_linear", False, None, "Interpolate the speed linearly (speed_interpolation = 'linear')"),
        param("planned_reference", False, None, "The planned reference (reference_model = 'planned')"),
        *parameters_of(ReferenceModelParameters),
        *parameters_of(PlannerParameters),
        *nominal_model_variables(NOMINAL),
        inp("psi", 0.0, "rad", "Measured heading, read only by the planned reference's governor"),
        out("psi_d", 0.0, "rad", "Desired heading"),
        out("psi_d_dot", 0.0, "rad/s", "Desired yaw rate"),
        out("psi_d_ddot", 0.0, "rad/s2", "Desired yaw acceleration"),
        out("U_cmd", 0.4, "m/s", "Commanded surge speed"),
    )

    def make_model(self) -> ReferenceGenerator:
        # the numeric tables hold their values in the FMU's units already (rad, m/s)
        ref = ReferenceGenerator(construct(
            ReferenceParameters, self,
            heading_points=self._points("heading"), speed_points=self._points("speed"),
            heading_interpolation="linear" if self.heading_linear else self.heading_interpolation,
            speed_interpolation="linear" if self.speed_linear else self.speed_interpolation,
            reference_model="planned" if self.planned_reference else self.reference_model,
            model=construct(ReferenceModelParameters, self),
            planner=construct(PlannerParameters, self, model=nominal_model(self, NOMINAL))))
        self.psi_d, self.psi_d_dot, self.psi_d_ddot, self.U_cmd = ref.initial()
        return ref

    def _points(self, prefix: str) -> tuple:
        """The numeric table ``prefix`` as ((t, value), ...); () when it is not used."""
        n, text = getattr(self, f"{prefix}_points"), TABLES[prefix][0]
        if not 0 <= n <= TABLE_POINTS:
            raise ParameterError(f"{prefix}_points", n, f"0 (the text table {text}) .. {TABLE_POINTS}")
        if n and text in self.strings_set_by_host:  # even when set to its default text
            raise ParameterError(f"{prefix}_points", n, f"0 when {text} is set ({getattr(self, text)!r}): "
                                                        "give the profile one way")
        return tuple((getattr(self, f"{prefix}_time_{k}"), getattr(self, f"{prefix}_value_{k}"))
                     for k in range(1, n + 1))

    def step(self, t: float, h: float) -> None:
        self.psi_d, self.psi_d_dot, self.psi_d_ddot, self.U_cmd = self.model.step(t, h, self.psi)
