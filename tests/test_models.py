"""Unit tests of the plain models (components/models/), without FMI: the parameter declarations."""
from __future__ import annotations

import dataclasses
import math

import pytest

from components.fmukit.variables import construct, parameters_of
from components.models.parameters import ParameterError
from components.models.physics import VehicleModel
from components.models.pid import PIDParameters
from components.models.smc import SMCParameters


def test_a_declared_range_is_checked_and_named_by_its_outside_name():
    with pytest.raises(ParameterError, match=r"parameter 'lambda' = -1.0 is invalid: valid is > 0"):
        SMCParameters(lam=-1.0).validate()
    with pytest.raises(ParameterError, match=r"'Kd' = -2.0 .* valid is >= 0"):
        PIDParameters(Kd=-2.0).validate()
    with pytest.raises(ParameterError, match=r"'N_ur' = 1.0 .* valid is <= 0"):
        VehicleModel(N_ur=1.0).validate()
    with pytest.raises(ParameterError, match=r"'phi' = nan .* a finite number"):
        SMCParameters(phi=math.nan).validate()


def test_the_variables_of_a_dataclass_and_its_construction_from_them_round_trip():
    """Every declared field becomes one variable with its default, unit and range, and a dataclass
    built back from variables set to other values carries exactly those values."""
    variables = {v.name: v for v in parameters_of(PIDParameters)}
    assert set(variables) == {"Kp", "Ki", "Kd"}  # model: a nested dataclass, not declared
    assert (variables["Kp"].start, variables["Kp"].unit, variables["Kp"].tunable) == (20.0, "N.m/rad", True)
    assert variables["Kd"].min == 0.0 and variables["Kd"].max is None
    assert parameters_of(SMCParameters)[0].name == "lambda" and parameters_of(SMCParameters)[0].min > 0.0
    values = type("Values", (), {"Kp": 2.5, "Ki": 7.0, "Kd": 0.5})()
    built = construct(PIDParameters, values, model=VehicleModel(m33=40.0))
    assert (built.Kp, built.Ki, built.Kd, built.model.m33) == (2.5, 7.0, 0.5, 40.0)
    for f in dataclasses.fields(SMCParameters):  # every SMC field but its nested model is declared
        assert f.name == "model" or "description" in f.metadata, f.name
